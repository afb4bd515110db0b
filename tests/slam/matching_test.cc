// ORB descriptor matching: Hamming distance, the keypoint grid, ratio-test
// matching between two views and projection matching on a synthetic rig scene.
#include <algorithm>
#include <bitset>
#include <cmath>
#include <memory>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include "graph/util/error.h"
#include "slam/camera/camera_model.h"
#include "slam/geometry/absolute_pose.h"
#include "slam/geometry/bearing_scene.h"
#include "slam/matching/descriptor_matching.h"
#include "slam/matching/hamming.h"
#include "slam/matching/keypoint_grid.h"
#include "slam/matching/projection_matching.h"

namespace mcoo {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDegrees = kPi / 180.0;
constexpr int kWidth = 640;
constexpr int kHeight = 480;

cv::Mat RandomDescriptor(std::mt19937_64* rng) {
  cv::Mat descriptor(1, kOrbDescriptorBytes, CV_8U);
  std::uniform_int_distribution<int> byte(0, 255);
  for (int i = 0; i < kOrbDescriptorBytes; ++i) descriptor.at<uint8_t>(0, i) = byte(*rng);
  return descriptor;
}

// `descriptor` with `flips` distinct random bits inverted.
cv::Mat FlipBits(const cv::Mat& descriptor, int flips, std::mt19937_64* rng) {
  cv::Mat flipped = descriptor.clone();
  std::vector<int> bits(8 * kOrbDescriptorBytes);
  for (size_t i = 0; i < bits.size(); ++i) bits[i] = static_cast<int>(i);
  std::shuffle(bits.begin(), bits.end(), *rng);
  for (int i = 0; i < flips; ++i) {
    flipped.at<uint8_t>(0, bits[static_cast<size_t>(i)] / 8) ^=
        static_cast<uint8_t>(1u << (bits[static_cast<size_t>(i)] % 8));
  }
  return flipped;
}

int ReferenceHamming(const uint8_t* a, const uint8_t* b) {
  int distance = 0;
  for (int i = 0; i < kOrbDescriptorBytes; ++i) {
    distance += static_cast<int>(std::bitset<8>(static_cast<unsigned>(a[i] ^ b[i])).count());
  }
  return distance;
}

std::shared_ptr<const CameraModel> MakePinhole() {
  return CreateCameraModel(ProjectionType::kPinhole, DistortionType::kNone, kWidth, kHeight,
                           {320.0, 320.0, 319.5, 239.5}, {});
}

// Features of one image and, per keypoint, the scene point it shows (-1 for clutter).
struct SyntheticImage {
  CameraFeatures features;
  std::vector<int> source;
};

// Keypoints at the projections of the visible points (pixel noise
// `noise_px`), descriptors with `flips` bit flips of each point's descriptor,
// plus `clutter` random keypoints with random descriptors, shuffled.
SyntheticImage RenderImage(const CameraModel& camera, const Rigid3d& cam_from_world,
                           const std::vector<Eigen::Vector3d>& points,
                           const std::vector<cv::Mat>& descriptors, double noise_px, int flips,
                           int clutter, std::mt19937_64* rng) {
  std::normal_distribution<double> noise(0.0, noise_px);
  struct Entry {
    Eigen::Vector2d pixel;
    cv::Mat descriptor;
    int source;
  };
  std::vector<Entry> entries;
  for (size_t i = 0; i < points.size(); ++i) {
    const std::optional<Eigen::Vector2d> pixel = camera.Project(cam_from_world * points[i]);
    if (!pixel) continue;
    const Eigen::Vector2d noisy = *pixel + Eigen::Vector2d(noise(*rng), noise(*rng));
    if (!camera.InImage(noisy)) continue;
    entries.push_back({noisy, FlipBits(descriptors[i], flips, rng), static_cast<int>(i)});
  }
  std::uniform_real_distribution<double> x(0.0, kWidth - 1.0);
  std::uniform_real_distribution<double> y(0.0, kHeight - 1.0);
  for (int i = 0; i < clutter; ++i) {
    entries.push_back({Eigen::Vector2d(x(*rng), y(*rng)), RandomDescriptor(rng), -1});
  }
  std::shuffle(entries.begin(), entries.end(), *rng);
  SyntheticImage image;
  for (const Entry& entry : entries) {
    image.features.keypoints.emplace_back(static_cast<float>(entry.pixel.x()),
                                          static_cast<float>(entry.pixel.y()), 31.0f);
    image.features.descriptors.push_back(entry.descriptor);
    image.features.bearings.push_back(
        camera.Unproject(entry.pixel).value_or(Eigen::Vector3d::UnitZ()));
    image.source.push_back(entry.source);
  }
  return image;
}

TEST(HammingTest, MatchesBitCount) {
  std::mt19937_64 rng(1);
  for (int trial = 0; trial < 50; ++trial) {
    const cv::Mat a = RandomDescriptor(&rng);
    const cv::Mat b = RandomDescriptor(&rng);
    EXPECT_EQ(HammingDistance(a.ptr<uint8_t>(0), b.ptr<uint8_t>(0)),
              ReferenceHamming(a.ptr<uint8_t>(0), b.ptr<uint8_t>(0)));
    EXPECT_EQ(HammingDistance(a, 0, FlipBits(a, 7, &rng), 0), 7);
  }
}

TEST(HammingTest, MedianBestDescriptorMatchesBruteForce) {
  std::mt19937_64 rng(2);
  for (int trial = 0; trial < 30; ++trial) {
    const cv::Mat base = RandomDescriptor(&rng);
    std::vector<cv::Mat> descriptors;
    std::vector<const uint8_t*> pointers;
    const int count = 1 + trial % 9;
    for (int i = 0; i < count; ++i) {
      descriptors.push_back(i % 4 == 3 ? RandomDescriptor(&rng) : FlipBits(base, 5 + i, &rng));
    }
    for (const cv::Mat& descriptor : descriptors) pointers.push_back(descriptor.ptr<uint8_t>(0));
    int expected = -1;
    int expected_median = 1 << 30;
    for (int i = 0; i < count; ++i) {
      std::vector<int> distances;
      for (int j = 0; j < count; ++j) {
        distances.push_back(ReferenceHamming(pointers[i], pointers[j]));
      }
      std::sort(distances.begin(), distances.end());
      if (distances[static_cast<size_t>((count - 1) / 2)] < expected_median) {
        expected_median = distances[static_cast<size_t>((count - 1) / 2)];
        expected = i;
      }
    }
    EXPECT_EQ(MedianBestDescriptorIndex(pointers), expected);
  }
  EXPECT_EQ(MedianBestDescriptorIndex({}), -1);
}

TEST(KeypointGridTest, QueryMatchesBruteForce) {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<float> x(-5.0f, kWidth + 5.0f);
  std::uniform_real_distribution<float> y(-5.0f, kHeight + 5.0f);
  std::vector<cv::KeyPoint> keypoints;
  for (int i = 0; i < 2000; ++i) keypoints.emplace_back(x(rng), y(rng), 7.0f);
  const KeypointGrid grid(keypoints, kWidth, kHeight, 13.0);
  std::vector<int> reused = {7, 7, 7};  // cleared by each query
  for (int query = 0; query < 200; ++query) {
    const Eigen::Vector2d pixel(x(rng), y(rng));
    const double radius = 1.0 + query % 40;
    std::vector<int> expected;
    for (size_t i = 0; i < keypoints.size(); ++i) {
      if ((Eigen::Vector2d(keypoints[i].pt.x, keypoints[i].pt.y) - pixel).norm() <= radius) {
        expected.push_back(static_cast<int>(i));
      }
    }
    EXPECT_EQ(grid.Query(pixel, radius), expected);
    grid.Query(pixel, radius, &reused);
    EXPECT_EQ(reused, expected);
  }
  EXPECT_THROW(KeypointGrid(keypoints, 0, kHeight), InputError);
  EXPECT_THROW(KeypointGrid(keypoints, kWidth, kHeight, 0.0), InputError);
}

TEST(DescriptorMatchingTest, OptionsCheck) {
  DescriptorMatchOptions options;
  EXPECT_NO_THROW(options.Check());
  options.max_ratio = 1.5;
  EXPECT_THROW(options.Check(), InputError);
  options = {};
  options.max_distance = 300;
  EXPECT_THROW(options.Check(), InputError);
}

TEST(DescriptorMatchingTest, RatioTestMatchingBetweenTwoViews) {
  std::mt19937_64 rng(4);
  const std::shared_ptr<const CameraModel> camera = MakePinhole();
  std::vector<Eigen::Vector3d> points;
  std::uniform_real_distribution<double> lateral(-12.0, 12.0);
  std::uniform_real_distribution<double> depth(4.0, 30.0);
  for (int i = 0; i < 1200; ++i) points.emplace_back(lateral(rng), 0.6 * lateral(rng), depth(rng));
  std::vector<cv::Mat> descriptors;
  for (size_t i = 0; i < points.size(); ++i) descriptors.push_back(RandomDescriptor(&rng));

  const Rigid3d cam_a_from_world = Rigid3d::Identity();
  const Rigid3d cam_b_from_world(
      Eigen::Quaterniond(Eigen::AngleAxisd(3.0 * kDegrees, Eigen::Vector3d::UnitY())),
      Eigen::Vector3d(-0.4, 0.05, -0.3));
  const SyntheticImage a =
      RenderImage(*camera, cam_a_from_world, points, descriptors, 0.5, 12, 300, &rng);
  const SyntheticImage b =
      RenderImage(*camera, cam_b_from_world, points, descriptors, 0.5, 12, 300, &rng);

  std::vector<bool> in_b(points.size(), false);
  for (int source : b.source) {
    if (source >= 0) in_b[static_cast<size_t>(source)] = true;
  }
  int common = 0;
  for (int source : a.source) common += (source >= 0 && in_b[static_cast<size_t>(source)]) ? 1 : 0;
  ASSERT_GT(common, 500);

  for (bool mutual : {true, false}) {
    DescriptorMatchOptions options;
    options.mutual_check = mutual;
    const std::vector<FeatureMatch> matches = MatchDescriptors(options, a.features, b.features);
    int correct = 0;
    int wrong = 0;
    for (const FeatureMatch& match : matches) {
      const int source_a = a.source[static_cast<size_t>(match.index_a)];
      const int source_b = b.source[static_cast<size_t>(match.index_b)];
      EXPECT_LE(match.distance, options.max_distance);
      if (source_a >= 0 && source_a == source_b) {
        ++correct;
      } else {
        ++wrong;
      }
    }
    EXPECT_GE(correct, 0.95 * common) << "mutual " << mutual;
    EXPECT_LT(wrong, 0.02 * static_cast<double>(matches.size())) << "mutual " << mutual;
  }
}

TEST(DescriptorMatchingTest, RejectsMalformedDescriptors) {
  CameraFeatures a;
  a.keypoints.emplace_back(1.0f, 1.0f, 7.0f);
  a.descriptors = cv::Mat(1, 16, CV_8U, cv::Scalar(0));
  CameraFeatures b;
  EXPECT_THROW(MatchDescriptors({}, a, b), InputError);
  a.descriptors = cv::Mat(1, 32, CV_8U, cv::Scalar(0));
  EXPECT_TRUE(MatchDescriptors({}, a, b).empty());
}

// A 4-camera surround rig of 90-degree pinholes in a cloud of points.
struct RigScene {
  Rig rig;
  std::vector<Rigid3d> body_from_cam;
  Rigid3d world_from_body;
  std::vector<Eigen::Vector3d> points;
  std::vector<ProjectionQuery> queries;
  MultiFrameFeatures frame;
  std::vector<std::vector<int>> source;  // [camera][keypoint]
};

RigScene MakeRigScene(uint64_t seed, int cameras) {
  std::mt19937_64 rng(seed);
  RigScene scene;
  scene.body_from_cam = SurroundRigBodyFromCam(cameras, 0.5, 0.2);
  const std::shared_ptr<const CameraModel> model = MakePinhole();
  for (int c = 0; c < cameras; ++c) {
    RigCamera camera;
    camera.name = "cam" + std::to_string(c);
    camera.model = model;
    camera.body_from_cam = scene.body_from_cam[static_cast<size_t>(c)];
    scene.rig.AddCamera(camera);
  }
  scene.world_from_body = RandomRigid(0.5, 10.0, &rng);
  scene.points = RandomPointsInShell(scene.world_from_body.translation, 4.0, 30.0, 4000, &rng);
  for (const Eigen::Vector3d& point : scene.points) {
    scene.queries.push_back({point, RandomDescriptor(&rng)});
  }
  std::vector<cv::Mat> descriptors;
  for (const ProjectionQuery& query : scene.queries) descriptors.push_back(query.descriptor);
  for (int c = 0; c < cameras; ++c) {
    const Rigid3d cam_from_world =
        (scene.world_from_body * scene.body_from_cam[static_cast<size_t>(c)]).Inverse();
    SyntheticImage image =
        RenderImage(*model, cam_from_world, scene.points, descriptors, 0.5, 12, 300, &rng);
    scene.frame.cameras.push_back(std::move(image.features));
    scene.source.push_back(std::move(image.source));
  }
  return scene;
}

TEST(ProjectionMatchingTest, OptionsCheck) {
  ProjectionMatchOptions options;
  EXPECT_NO_THROW(options.Check());
  options.search_radius_px = 0.0;
  EXPECT_THROW(options.Check(), InputError);
  options = {};
  options.grid_cell_px = -1.0;
  EXPECT_THROW(options.Check(), InputError);
}

TEST(ProjectionMatchingTest, RecoversCorrespondencesAndPose) {
  for (int cameras : {2, 4}) {
    const RigScene scene = MakeRigScene(10 + static_cast<uint64_t>(cameras), cameras);
    // A prediction off by 0.2 degrees and 3 cm, as from a motion model.
    std::mt19937_64 rng(99);
    const Rigid3d predicted = scene.world_from_body * RandomRigid(0.2 * kDegrees, 0.03, &rng);
    const ProjectionMatchOptions options;
    const std::vector<ProjectionMatch> matches =
        MatchByProjection(options, scene.rig, predicted, scene.frame, scene.queries);

    // Observations whose keypoint lies well inside the image are expected back.
    int expected = 0;
    for (size_t c = 0; c < scene.frame.cameras.size(); ++c) {
      const CameraFeatures& features = scene.frame.cameras[c];
      for (size_t k = 0; k < features.size(); ++k) {
        const Eigen::Vector2d pixel(features.keypoints[k].pt.x, features.keypoints[k].pt.y);
        if (scene.source[c][k] >= 0 && scene.rig.camera(c).model->InImage(pixel, 6.0)) ++expected;
      }
    }
    ASSERT_GT(expected, 300 * cameras);
    int correct = 0;
    int wrong = 0;
    std::vector<std::vector<bool>> taken(scene.frame.cameras.size());
    for (size_t c = 0; c < taken.size(); ++c) taken[c].assign(scene.frame.cameras[c].size(), false);
    for (const ProjectionMatch& match : matches) {
      const size_t c = static_cast<size_t>(match.camera);
      const size_t k = static_cast<size_t>(match.keypoint);
      EXPECT_FALSE(taken[c][k]) << "keypoint matched twice";
      taken[c][k] = true;
      EXPECT_LE(match.pixel_error_px, options.search_radius_px);
      if (scene.source[c][k] == match.query_index) {
        ++correct;
      } else {
        ++wrong;
      }
    }
    EXPECT_GE(correct, 0.95 * expected) << cameras << " cameras";
    EXPECT_LT(wrong, 0.02 * static_cast<double>(matches.size())) << cameras << " cameras";

    // Cameras matched in parallel give the same matches, in the same order.
    for (const int threads : {2, 3, 8}) {
      ProjectionMatchOptions parallel = options;
      parallel.threads = threads;
      const std::vector<ProjectionMatch> again =
          MatchByProjection(parallel, scene.rig, predicted, scene.frame, scene.queries);
      ASSERT_EQ(again.size(), matches.size()) << threads << " threads";
      for (size_t m = 0; m < matches.size(); ++m) {
        EXPECT_EQ(again[m].query_index, matches[m].query_index);
        EXPECT_EQ(again[m].camera, matches[m].camera);
        EXPECT_EQ(again[m].keypoint, matches[m].keypoint);
      }
    }

    const std::vector<BearingPointCorrespondence> correspondences =
        ToCorrespondences(matches, scene.frame, scene.queries);
    ASSERT_EQ(correspondences.size(), matches.size());
    const std::optional<AbsolutePoseResult> pose =
        EstimateGeneralizedAbsolutePose({}, scene.body_from_cam, correspondences);
    ASSERT_TRUE(pose.has_value());
    EXPECT_LT(
        RotationAngle(pose->world_from_body.rotation * scene.world_from_body.rotation.conjugate()) /
            kDegrees,
        0.05);
    EXPECT_LT((pose->world_from_body.translation - scene.world_from_body.translation).norm(), 0.02);
    EXPECT_GE(pose->num_inliers, correct * 9 / 10);
  }
}

TEST(ProjectionMatchingTest, RejectsCameraCountMismatch) {
  RigScene scene = MakeRigScene(5, 2);
  scene.frame.cameras.pop_back();
  EXPECT_THROW(MatchByProjection({}, scene.rig, scene.world_from_body, scene.frame, scene.queries),
               InputError);
  RigScene full = MakeRigScene(5, 2);
  ProjectionMatchOptions options;
  options.threads = 0;
  EXPECT_THROW(MatchByProjection(options, full.rig, full.world_from_body, full.frame, full.queries),
               InputError);
}

}  // namespace
}  // namespace mcoo
