// Object-aided matching: ObjectTagger's keys (track ids chained over time,
// joined across cameras through view groups, keypoints inside outlines) and
// MatchEpipolar's use of them (no cross-object partner; own-object
// partners ranked among themselves).

#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "slam/matching/hamming.h"
#include "slam/matching/object_tags.h"
#include "slam/pipeline/local_mapping.h"

namespace mcoo {
namespace {

Detection MakeDetection(double x0, double y0, double x1, double y1, std::optional<int64_t> track,
                        std::optional<int64_t> group, bool outline = false) {
  Detection detection;
  detection.label = "car";
  detection.score = 0.9;
  detection.bbox = {x0, y0, x1, y1};
  detection.track_id = track;
  detection.view_group = group;
  if (outline) {
    // A diamond inscribed in the box: its corners are outside.
    const double cx = 0.5 * (x0 + x1);
    const double cy = 0.5 * (y0 + y1);
    detection.contour = {{cx, y0}, {x1, cy}, {cx, y1}, {x0, cy}};
  }
  return detection;
}

CameraFeatures KeypointsAt(const std::vector<cv::Point2f>& pixels) {
  CameraFeatures features;
  for (const cv::Point2f& pixel : pixels) {
    features.keypoints.emplace_back(pixel, 8.0f);
    features.bearings.push_back(Eigen::Vector3d(pixel.x, pixel.y, 500.0).normalized());
  }
  features.descriptors = cv::Mat::zeros(static_cast<int>(pixels.size()), kOrbDescriptorBytes, CV_8U);
  return features;
}

TEST(ObjectTagger, KeysFollowTracksAndViewGroups) {
  ObjectTagger tagger;
  MultiFrameFeatures features;
  // Camera 0: inside A's box, inside B's diamond, in B's box but outside the
  // diamond, in A and C at once (contested), background.
  features.cameras.push_back(KeypointsAt({{15, 15}, {150, 150}, {101, 101}, {45, 45}, {400, 400}}));
  // Camera 1: inside D (same object as A through view group 7), inside an
  // untracked detection.
  features.cameras.push_back(KeypointsAt({{320, 240}, {20, 20}}));

  FramePerception first;
  CameraPerception cam0;
  cam0.camera_index = 0;
  cam0.detections.push_back(MakeDetection(10, 10, 50, 50, 3, 7));            // A
  cam0.detections.push_back(MakeDetection(100, 100, 200, 200, 4, 8, true));  // B
  cam0.detections.push_back(MakeDetection(40, 40, 60, 60, 5, std::nullopt));  // C
  CameraPerception cam1;
  cam1.camera_index = 1;
  cam1.detections.push_back(MakeDetection(300, 200, 340, 280, 3, 7));  // D: track 3 of camera 1
  cam1.detections.push_back(MakeDetection(0, 0, 40, 40, std::nullopt, std::nullopt));
  first.cameras = {cam0, cam1};

  const auto tags = tagger.TagKeypoints(first, features);
  ASSERT_EQ(tags.size(), 2u);
  ASSERT_EQ(tags[0].size(), 5u);
  EXPECT_NE(tags[0][0], kNoObjectKey);
  EXPECT_NE(tags[0][1], kNoObjectKey);
  EXPECT_NE(tags[0][0], tags[0][1]);
  EXPECT_EQ(tags[0][2], kNoObjectKey);  // outside the outline
  EXPECT_EQ(tags[0][3], kNoObjectKey);  // claimed by two objects
  EXPECT_EQ(tags[0][4], kNoObjectKey);  // background
  EXPECT_EQ(tags[1][1], kNoObjectKey);  // untracked detection
  // Track 3 of camera 0 and track 3 of camera 1 are different keys, joined
  // by the view group.
  EXPECT_NE(tags[1][0], tags[0][0]);
  EXPECT_EQ(tagger.Resolve(tags[1][0]), tagger.Resolve(tags[0][0]));
  EXPECT_NE(tagger.Resolve(tags[0][1]), tagger.Resolve(tags[0][0]));

  // Later: camera 0's track 4 (B) is seen again and now shares a view group
  // with camera 1's track 9: the keys join from then on.
  FramePerception later;
  cam0.detections = {MakeDetection(100, 100, 200, 200, 4, 2)};
  cam1.detections = {MakeDetection(300, 200, 340, 280, 9, 2)};
  later.cameras = {cam0, cam1};
  const auto again = tagger.TagKeypoints(later, features);
  EXPECT_EQ(again[0][1], tags[0][1]);  // same track, same key
  EXPECT_EQ(tagger.Resolve(again[1][0]), tagger.Resolve(tags[0][1]));
  EXPECT_EQ(tagger.Resolve(kNoObjectKey), kNoObjectKey);
  // A (cam 0 track 3, cam 1 track 3) and B (cam 0 track 4, cam 1 track 9).
  EXPECT_EQ(tagger.size(), 5u);  // A, B, C, D, and camera 1's track 9
}

// Two views along x; view a sees one keypoint whose ray passes through two
// scene points, both on the epipolar line in view b.
class ObjectAidedEpipolar : public ::testing::Test {
 protected:
  void SetUp() override {
    std::mt19937_64 rng(5);
    std::uniform_int_distribution<int> byte(0, 255);
    reference_ = cv::Mat(1, kOrbDescriptorBytes, CV_8U);
    for (int i = 0; i < kOrbDescriptorBytes; ++i) reference_.at<uint8_t>(0, i) = byte(rng);
    cam_b_.translation = Eigen::Vector3d(1.0, 0.0, 0.0);
    const Eigen::Vector3d ray = Eigen::Vector3d(0.1, 0.05, 1.0).normalized();
    a_ = WithBearings({ray}, {reference_});
    near_ = 5.0 * ray;  // the true point
    far_ = 9.0 * ray;   // another object's point along the same ray
  }

  static CameraFeatures WithBearings(const std::vector<Eigen::Vector3d>& bearings,
                                     const std::vector<cv::Mat>& descriptors) {
    CameraFeatures features;
    features.descriptors = cv::Mat(static_cast<int>(bearings.size()), kOrbDescriptorBytes, CV_8U);
    for (size_t i = 0; i < bearings.size(); ++i) {
      features.keypoints.emplace_back(cv::Point2f(0, 0), 8.0f);
      features.bearings.push_back(bearings[i]);
      descriptors[i].copyTo(features.descriptors.row(static_cast<int>(i)));
    }
    return features;
  }

  cv::Mat Flipped(int bits) const {
    cv::Mat flipped = reference_.clone();
    for (int b = 0; b < bits; ++b) flipped.at<uint8_t>(0, b / 8) ^= static_cast<uint8_t>(1 << (b % 8));
    return flipped;
  }

  Eigen::Vector3d InB(const Eigen::Vector3d& point) const {
    return (point - cam_b_.translation).normalized();
  }

  std::vector<FeatureMatch> Match(const CameraFeatures& b, const std::vector<int32_t>& tags_a,
                                  const std::vector<int32_t>& tags_b) const {
    return MatchEpipolar(a_, Rigid3d(), {}, b, cam_b_, {}, 1.0, DescriptorMatchOptions(), tags_a,
                         tags_b);
  }

  cv::Mat reference_;
  Rigid3d cam_b_;
  CameraFeatures a_;
  Eigen::Vector3d near_;
  Eigen::Vector3d far_;
};

TEST_F(ObjectAidedEpipolar, KeypointNeverMatchesAnotherObject) {
  // b: the true point (object 1, 10 bits off) and another object's point
  // whose texture is identical to a's keypoint (object 2, 0 bits off).
  const CameraFeatures b = WithBearings({InB(near_), InB(far_)}, {Flipped(10), Flipped(0)});
  const std::vector<FeatureMatch> plain = Match(b, {}, {});
  ASSERT_EQ(plain.size(), 1u);
  EXPECT_EQ(plain[0].index_b, 1);  // the look-alike on the other object
  const std::vector<FeatureMatch> aided = Match(b, {1}, {1, 2});
  ASSERT_EQ(aided.size(), 1u);
  EXPECT_EQ(aided[0].index_b, 0);
  EXPECT_EQ(aided[0].distance, 10);
  // Background keypoints in a (untagged) match as before.
  const std::vector<FeatureMatch> background = Match(b, {kNoObjectKey}, {1, 2});
  ASSERT_EQ(background.size(), 1u);
  EXPECT_EQ(background[0].index_b, 1);
}

TEST_F(ObjectAidedEpipolar, OwnObjectPartnerPassesTheRatioTestAmongItsOwn) {
  // b: the true point on object 1 (10 bits off) and a background corner
  // almost as similar (11 bits): the plain ratio test (10 / 11 > 0.8)
  // refuses both; among object 1's candidates the true one stands alone.
  const CameraFeatures b = WithBearings({InB(near_), InB(far_)}, {Flipped(10), Flipped(11)});
  EXPECT_TRUE(Match(b, {}, {}).empty());
  const std::vector<FeatureMatch> aided = Match(b, {1}, {1, kNoObjectKey});
  ASSERT_EQ(aided.size(), 1u);
  EXPECT_EQ(aided[0].index_b, 0);
  // Tags of the wrong size are ignored (plain matching).
  EXPECT_TRUE(Match(b, {1, 1}, {1, kNoObjectKey}).empty());
}

}  // namespace
}  // namespace mcoo
