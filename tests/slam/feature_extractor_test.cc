#include "slam/features/feature_extractor.h"

#include <set>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "graph/util/error.h"
#include "test_util.h"

namespace mcoo {
namespace {

// A textured test image: blurred noise plus rectangles of many sizes, so
// corners exist everywhere at several scales.
cv::Mat TexturedImage(int width, int height, uint64_t seed) {
  cv::Mat image(height, width, CV_8UC1);
  cv::RNG rng(seed);
  rng.fill(image, cv::RNG::UNIFORM, 0, 255);
  cv::GaussianBlur(image, image, cv::Size(5, 5), 1.5);
  for (int i = 0; i < 400; ++i) {
    const int x = rng.uniform(0, width);
    const int y = rng.uniform(0, height);
    const int size = rng.uniform(4, 40);
    cv::rectangle(image, cv::Rect(x, y, size, size), cv::Scalar(rng.uniform(0, 255)), cv::FILLED);
  }
  return image;
}

std::unique_ptr<CameraModel> Pinhole(int width, int height) {
  return CreateCameraModel(ProjectionType::kPinhole, DistortionType::kNone, width, height,
                           {400.0, 400.0, width / 2.0 - 0.5, height / 2.0 - 0.5}, {});
}

TEST(BucketKeypoints, SpreadsAcrossCellsBeforeFillingByResponse) {
  std::vector<cv::KeyPoint> keypoints;
  // 100 strong corners in the top-left cell, 1 weak corner in each other cell.
  for (int i = 0; i < 100; ++i) keypoints.emplace_back(cv::Point2f(5.0f + i % 10, 5.0f + i / 10), 7, -1, 100.0f + i);
  for (int row = 0; row < 2; ++row) {
    for (int col = 0; col < 2; ++col) {
      if (row == 0 && col == 0) continue;
      keypoints.emplace_back(cv::Point2f(50.0f * col + 25, 50.0f * row + 25), 7, -1, 1.0f);
    }
  }
  const std::vector<size_t> kept = BucketKeypoints(keypoints, 100, 100, 2, 2, 8);
  ASSERT_EQ(kept.size(), 8u);
  // Every weak corner of the other three cells survives.
  for (size_t weak = 100; weak < 103; ++weak) {
    EXPECT_NE(std::find(kept.begin(), kept.end(), weak), kept.end()) << weak;
  }
  // The dense cell fills the rest with its strongest corners.
  EXPECT_NE(std::find(kept.begin(), kept.end(), 99u), kept.end());
  EXPECT_EQ(std::find(kept.begin(), kept.end(), 0u), kept.end());
}

TEST(FeatureExtractor, FindsSpreadFeaturesWithBearings) {
  const cv::Mat image = TexturedImage(640, 480, 1);
  const auto camera = Pinhole(640, 480);
  FeatureExtractorOptions options;
  options.max_features = 800;
  const CameraFeatures features = ExtractFeatures(image, cv::Mat(), *camera, options);
  EXPECT_LE(features.size(), 800u);
  EXPECT_GT(features.size(), 600u);
  ASSERT_EQ(features.descriptors.rows, static_cast<int>(features.size()));
  EXPECT_EQ(features.descriptors.cols, 32);
  ASSERT_EQ(features.bearings.size(), features.size());
  std::set<int> cells;
  for (size_t i = 0; i < features.size(); ++i) {
    const cv::Point2f& pt = features.keypoints[i].pt;
    const auto expected = camera->Unproject(Eigen::Vector2d(pt.x, pt.y));
    ASSERT_TRUE(expected.has_value());
    EXPECT_TRUE(features.bearings[i].isApprox(*expected, 1e-12));
    EXPECT_NEAR(features.bearings[i].norm(), 1.0, 1e-12);
    cells.insert(static_cast<int>(pt.y * 6 / 480) * 8 + static_cast<int>(pt.x * 8 / 640));
  }
  EXPECT_GE(cells.size(), 44u);  // of 48 grid cells
}

TEST(FeatureExtractor, HonoursTheIgnoreMask) {
  const cv::Mat image = TexturedImage(640, 480, 2);
  cv::Mat mask = cv::Mat::zeros(480, 640, CV_8UC1);
  mask(cv::Rect(0, 360, 640, 120)).setTo(255);  // the vehicle body at the bottom
  const CameraFeatures features = ExtractFeatures(image, mask, *Pinhole(640, 480));
  ASSERT_GT(features.size(), 300u);
  for (const cv::KeyPoint& keypoint : features.keypoints) EXPECT_LT(keypoint.pt.y, 360.0f);
}

TEST(FeatureExtractor, SkipsPixelsOutsideTheFisheyeCircle) {
  // Equidistant fisheye valid to ~180 degrees; f = 100 px puts the 90-degree
  // circle at 157 px and the model's limit well inside the image corners.
  const auto camera = CreateCameraModel(ProjectionType::kPinhole, DistortionType::kEquidistant, 640,
                                        480, {100.0, 100.0, 319.5, 239.5}, {0.0, 0.0, 0.0, 0.0});
  const CameraFeatures features = ExtractFeatures(TexturedImage(640, 480, 3), cv::Mat(), *camera);
  ASSERT_GT(features.size(), 100u);
  bool beyond_90_degrees = false;
  for (size_t i = 0; i < features.size(); ++i) {
    EXPECT_TRUE(camera->Unproject(Eigen::Vector2d(features.keypoints[i].pt.x,
                                                  features.keypoints[i].pt.y)));
    beyond_90_degrees = beyond_90_degrees || features.bearings[i].z() < 0;
  }
  EXPECT_TRUE(beyond_90_degrees);
}

TEST(FeatureExtractor, RejectsBadInput) {
  const auto camera = Pinhole(64, 48);
  EXPECT_THROW(ExtractFeatures(cv::Mat(48, 64, CV_8UC3), cv::Mat(), *camera), InputError);
  EXPECT_THROW(ExtractFeatures(cv::Mat(48, 64, CV_8UC1), cv::Mat(10, 10, CV_8UC1), *camera),
               InputError);
  FeatureExtractorOptions options;
  options.grid_cols = 0;
  EXPECT_THROW(options.Check(), InputError);
  EXPECT_EQ(ExtractFeatures(cv::Mat(), cv::Mat(), *camera).size(), 0u);
}

TEST(FeatureExtractor, WorksOnRealKittiImages) {
  MCOO_REQUIRE_SHARED_DATA("kitti07_mono/image_0/000000.png");
  const cv::Mat image = cv::imread(
      (testing::SharedDataDir() / "kitti07_mono/image_0/000000.png").string(), cv::IMREAD_GRAYSCALE);
  ASSERT_FALSE(image.empty());
  const auto camera = CreateCameraModel(ProjectionType::kPinhole, DistortionType::kNone, image.cols,
                                        image.rows, {707.0912, 707.0912, 601.8873, 183.1104}, {});
  const CameraFeatures features = ExtractFeatures(image, cv::Mat(), *camera);
  EXPECT_GT(features.size(), 900u);
  std::set<int> cells;
  for (const cv::KeyPoint& keypoint : features.keypoints) {
    cells.insert(static_cast<int>(keypoint.pt.y * 6 / image.rows) * 8 +
                 static_cast<int>(keypoint.pt.x * 8 / image.cols));
  }
  EXPECT_GE(cells.size(), 40u);
}

}  // namespace
}  // namespace mcoo
