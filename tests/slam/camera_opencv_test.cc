// The camera models against OpenCV's independent implementations:
// cv::projectPoints / cv::undistortPoints (pinhole + radtan), cv::fisheye
// (Kannala-Brandt) and cv::omnidir (MEI unified + radtan).

#include <cmath>
#include <memory>
#include <optional>
#include <random>
#include <vector>

#include <gtest/gtest.h>
#include <Eigen/Core>
#include <opencv2/calib3d.hpp>
#include <opencv2/ccalib/omnidir.hpp>
#include <opencv2/core.hpp>

#include "slam/camera/camera_model.h"

namespace mcoo {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;

Eigen::Vector3d Ray(double theta, double phi) {
  return Eigen::Vector3d(std::sin(theta) * std::cos(phi), std::sin(theta) * std::sin(phi),
                         std::cos(theta));
}

// Random points at incidence angles in [min_theta, max_theta] and depths
// spread over three decades.
std::vector<Eigen::Vector3d> RandomPoints(int count, double min_theta, double max_theta,
                                          unsigned seed) {
  std::mt19937 random(seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::vector<Eigen::Vector3d> points;
  for (int i = 0; i < count; ++i) {
    const double theta = min_theta + (max_theta - min_theta) * unit(random);
    const double depth = std::pow(10.0, -1.0 + 3.0 * unit(random));
    points.push_back(depth * Ray(theta, 2.0 * kPi * unit(random)));
  }
  return points;
}

cv::Mat ToCvPoints3(const std::vector<Eigen::Vector3d>& points) {
  cv::Mat mat(1, static_cast<int>(points.size()), CV_64FC3);
  for (size_t i = 0; i < points.size(); ++i) {
    mat.at<cv::Vec3d>(0, static_cast<int>(i)) = {points[i].x(), points[i].y(), points[i].z()};
  }
  return mat;
}

cv::Mat ToCvPoints2(const std::vector<Eigen::Vector2d>& points) {
  cv::Mat mat(1, static_cast<int>(points.size()), CV_64FC2);
  for (size_t i = 0; i < points.size(); ++i) {
    mat.at<cv::Vec2d>(0, static_cast<int>(i)) = {points[i].x(), points[i].y()};
  }
  return mat;
}

Eigen::Vector2d At(const cv::Mat& mat, size_t i) {
  const cv::Vec2d value = mat.reshape(2, 1).at<cv::Vec2d>(0, static_cast<int>(i));
  return {value[0], value[1]};
}

cv::Mat CameraMatrix(double fx, double fy, double cx, double cy) {
  return (cv::Mat_<double>(3, 3) << fx, 0, cx, 0, fy, cy, 0, 0, 1);
}

// A pixel grid over the whole image.
std::vector<Eigen::Vector2d> PixelGrid(int width, int height, double step) {
  std::vector<Eigen::Vector2d> pixels;
  for (double y = 0; y <= height - 1; y += step) {
    for (double x = 0; x <= width - 1; x += step) pixels.emplace_back(x, y);
  }
  return pixels;
}

const cv::Mat kZero3 = cv::Mat::zeros(1, 3, CV_64F);

// EuRoC cam0.
const std::vector<double> kEurocK = {458.654, 457.296, 367.215, 248.375};
const std::vector<double> kEurocD = {-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05};

TEST(CameraVsOpenCv, PinholeRadtanProjectMatchesProjectPoints) {
  const auto camera = CreateCameraModel(ProjectionType::kPinhole, DistortionType::kRadtan, 752, 480,
                                        kEurocK, kEurocD);
  const std::vector<Eigen::Vector3d> points = RandomPoints(2000, 0.0, 80 * kDeg, 1);
  std::vector<cv::Point2d> expected;
  cv::projectPoints(ToCvPoints3(points), kZero3, kZero3,
                    CameraMatrix(kEurocK[0], kEurocK[1], kEurocK[2], kEurocK[3]), cv::Mat(kEurocD),
                    expected);
  for (size_t i = 0; i < points.size(); ++i) {
    const std::optional<Eigen::Vector2d> pixel = camera->Project(points[i]);
    ASSERT_TRUE(pixel.has_value());
    const Eigen::Vector2d cv_pixel(expected[i].x, expected[i].y);
    EXPECT_LT((*pixel - cv_pixel).norm(), 1e-9 * (1.0 + cv_pixel.norm())) << points[i].transpose();
  }
}

TEST(CameraVsOpenCv, PinholeRadtanUnprojectMatchesUndistortPoints) {
  const auto camera = CreateCameraModel(ProjectionType::kPinhole, DistortionType::kRadtan, 752, 480,
                                        kEurocK, kEurocD);
  const std::vector<Eigen::Vector2d> pixels = PixelGrid(752, 480, 8.0);
  cv::Mat undistorted;
  // OpenCV iterates a fixed point; enough iterations make it converge here.
  cv::undistortPoints(ToCvPoints2(pixels), undistorted,
                      CameraMatrix(kEurocK[0], kEurocK[1], kEurocK[2], kEurocK[3]),
                      cv::Mat(kEurocD), cv::noArray(), cv::noArray(),
                      cv::TermCriteria(cv::TermCriteria::COUNT, 300, 0.0));
  for (size_t i = 0; i < pixels.size(); ++i) {
    const std::optional<Eigen::Vector3d> bearing = camera->Unproject(pixels[i]);
    ASSERT_TRUE(bearing.has_value()) << pixels[i].transpose();
    const Eigen::Vector2d normalized = bearing->head<2>() / bearing->z();
    EXPECT_LT((normalized - At(undistorted, i)).norm(), 1e-9) << pixels[i].transpose();
  }
}

// TUM-VI cam0 (Kalibr pinhole-equidistant).
const std::vector<double> kTumK = {190.97847715128717, 190.9733070521226, 254.93170605935475,
                                   256.8974428996504};
const std::vector<double> kTumD = {0.0034823894022493434, 0.0007150348452162257,
                                   -0.0020532361418706202, 0.00020293673591811182};

TEST(CameraVsOpenCv, KannalaBrandtProjectMatchesFisheyeProjectPoints) {
  const auto camera = CreateCameraModel(ProjectionType::kPinhole, DistortionType::kEquidistant, 512,
                                        512, kTumK, kTumD);
  // cv::fisheye is only defined in front of the camera (z > 0); crowd some
  // points against 90 degrees, where x/z is huge.
  std::vector<Eigen::Vector3d> points = RandomPoints(1000, 0.0, 89.0 * kDeg, 2);
  const std::vector<Eigen::Vector3d> wide = RandomPoints(1000, 80.0 * kDeg, 89.99 * kDeg, 3);
  points.insert(points.end(), wide.begin(), wide.end());
  points.emplace_back(0.0, 0.0, 1.0);
  points.emplace_back(1e-9, -2e-9, 1.0);
  std::vector<cv::Point2d> expected;
  cv::fisheye::projectPoints(ToCvPoints3(points), expected, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0),
                             cv::Matx33d(CameraMatrix(kTumK[0], kTumK[1], kTumK[2], kTumK[3])),
                             cv::Vec4d(kTumD[0], kTumD[1], kTumD[2], kTumD[3]));
  for (size_t i = 0; i < points.size(); ++i) {
    const std::optional<Eigen::Vector2d> pixel = camera->Project(points[i]);
    ASSERT_TRUE(pixel.has_value());
    const Eigen::Vector2d cv_pixel(expected[i].x, expected[i].y);
    EXPECT_LT((*pixel - cv_pixel).norm(), 1e-9) << points[i].transpose();
  }
}

// A documented difference: cv::fisheye divides by z first, so a point behind
// the camera lands where its mirror image -p does. The model here instead
// measures theta from the optical axis and sees it beyond 90 degrees.
TEST(CameraVsOpenCv, FisheyeProjectPointsMirrorsPointsBehindTheCamera) {
  const auto camera = CreateCameraModel(ProjectionType::kPinhole, DistortionType::kEquidistant, 512,
                                        512, kTumK, kTumD);
  const Eigen::Vector3d behind = 2.0 * Ray(100.0 * kDeg, 0.4);
  std::vector<cv::Point2d> expected;
  cv::fisheye::projectPoints(ToCvPoints3({behind}), expected, cv::Vec3d(0, 0, 0),
                             cv::Vec3d(0, 0, 0),
                             cv::Matx33d(CameraMatrix(kTumK[0], kTumK[1], kTumK[2], kTumK[3])),
                             cv::Vec4d(kTumD[0], kTumD[1], kTumD[2], kTumD[3]));
  const Eigen::Vector2d cv_pixel(expected[0].x, expected[0].y);
  EXPECT_LT((*camera->Project(-behind) - cv_pixel).norm(), 1e-9);
  const std::optional<Eigen::Vector2d> ours = camera->Project(behind);
  ASSERT_TRUE(ours.has_value());
  EXPECT_GT((*ours - cv_pixel).norm(), 100.0);
  // Ours is 100 degrees off-axis along the azimuth of the point.
  const std::optional<Eigen::Vector3d> bearing = camera->Unproject(*ours);
  ASSERT_TRUE(bearing.has_value());
  EXPECT_NEAR(CameraModel::IncidenceAngle(*bearing), 100.0 * kDeg, 1e-9);
}

TEST(CameraVsOpenCv, KannalaBrandtUnprojectMatchesFisheyeUndistortPoints) {
  const auto camera = CreateCameraModel(ProjectionType::kPinhole, DistortionType::kEquidistant, 512,
                                        512, kTumK, kTumD);
  const std::vector<Eigen::Vector2d> pixels = PixelGrid(512, 512, 4.0);
  cv::Mat undistorted;
  cv::fisheye::undistortPoints(
      ToCvPoints2(pixels), undistorted,
      cv::Matx33d(CameraMatrix(kTumK[0], kTumK[1], kTumK[2], kTumK[3])),
      cv::Vec4d(kTumD[0], kTumD[1], kTumD[2], kTumD[3]), cv::noArray(), cv::noArray(),
      cv::TermCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 50, 1e-15));
  int compared = 0;
  for (size_t i = 0; i < pixels.size(); ++i) {
    const std::optional<Eigen::Vector3d> bearing = camera->Unproject(pixels[i]);
    ASSERT_TRUE(bearing.has_value()) << pixels[i].transpose();
    // OpenCV returns x/z, y/z: only meaningful well in front of the camera.
    if (CameraModel::IncidenceAngle(*bearing) > 85.0 * kDeg) continue;
    ++compared;
    const Eigen::Vector2d normalized = bearing->head<2>() / bearing->z();
    EXPECT_LT((normalized - At(undistorted, i)).norm(), 1e-9 * (1.0 + normalized.norm()))
        << pixels[i].transpose();
  }
  EXPECT_GT(compared, static_cast<int>(pixels.size()) / 3);
}

// A 640x480 MEI fisheye beyond 180 degrees.
constexpr double kXi = 1.7;
const std::vector<double> kMeiK = {370, 372, 318, 241};
const std::vector<double> kMeiD = {-0.2, 0.05, 3e-4, -2e-4};

std::unique_ptr<CameraModel> MeiCamera() {
  return CreateCameraModel(ProjectionType::kUnified, DistortionType::kRadtan, 640, 480,
                           {kXi, kMeiK[0], kMeiK[1], kMeiK[2], kMeiK[3]}, kMeiD);
}

TEST(CameraVsOpenCv, UnifiedRadtanProjectMatchesOmnidirProjectPoints) {
  const auto camera = MeiCamera();
  // Includes points behind the camera: cv::omnidir goes through the sphere.
  const std::vector<Eigen::Vector3d> points =
      RandomPoints(3000, 0.0, 0.999 * camera->MaxIncidenceAngle(), 4);
  cv::Mat expected;
  cv::omnidir::projectPoints(ToCvPoints3(points), expected, kZero3, kZero3,
                             CameraMatrix(kMeiK[0], kMeiK[1], kMeiK[2], kMeiK[3]), kXi,
                             cv::Mat(kMeiD).reshape(1, 1));
  int behind = 0;
  for (size_t i = 0; i < points.size(); ++i) {
    const std::optional<Eigen::Vector2d> pixel = camera->Project(points[i]);
    ASSERT_TRUE(pixel.has_value());
    EXPECT_LT((*pixel - At(expected, i)).norm(), 1e-9) << points[i].transpose();
    if (points[i].z() < 0) ++behind;
  }
  EXPECT_GT(behind, 100);
}

// cv::omnidir::undistortPoints has changed its output over time: OpenCV 4.6
// (Debian 12) returns the perspective point (xs / zs, ys / zs), later
// versions the point on the unified plane (xs, ys) / (zs + xi). Both are
// compared here, the convention being read off an off-axis probe pixel.
TEST(CameraVsOpenCv, UnifiedRadtanUnprojectMatchesOmnidirUndistortPoints) {
  const auto camera = MeiCamera();
  const std::vector<Eigen::Vector2d> pixels = PixelGrid(640, 480, 4.0);
  const cv::Mat xi = (cv::Mat_<double>(1, 1) << kXi);
  const auto undistort = [&](const std::vector<Eigen::Vector2d>& input) {
    cv::Mat undistorted;
    cv::omnidir::undistortPoints(ToCvPoints2(input), undistorted,
                                 CameraMatrix(kMeiK[0], kMeiK[1], kMeiK[2], kMeiK[3]),
                                 cv::Mat(kMeiD).reshape(1, 1), xi, cv::Mat::eye(3, 3, CV_64F));
    return undistorted;
  };
  const auto perspective = [](const Eigen::Vector3d& bearing) -> Eigen::Vector2d {
    return bearing.head<2>() / bearing.z();
  };
  const auto unified_plane = [](const Eigen::Vector3d& bearing) -> Eigen::Vector2d {
    return bearing.head<2>() / (bearing.z() + kXi);
  };
  const Eigen::Vector2d probe(500.0, 300.0);
  const Eigen::Vector2d cv_probe = At(undistort({probe}), 0);
  const std::optional<Eigen::Vector3d> probe_bearing = camera->Unproject(probe);
  ASSERT_TRUE(probe_bearing.has_value());
  const bool plane_convention = (unified_plane(*probe_bearing) - cv_probe).norm() <
                                (perspective(*probe_bearing) - cv_probe).norm();
  RecordProperty("omnidir_undistort_convention",
                 plane_convention ? "unified_plane" : "perspective");

  const cv::Mat undistorted = undistort(pixels);
  int compared = 0;
  int beyond_60 = 0;
  for (size_t i = 0; i < pixels.size(); ++i) {
    const std::optional<Eigen::Vector3d> bearing = camera->Unproject(pixels[i]);
    if (!bearing) continue;
    // OpenCV removes the distortion with 20 fixed-point iterations, which
    // converge where it is mild; the perspective form needs z well above 0.
    if (unified_plane(*bearing).norm() > 0.6) continue;
    if (!plane_convention && bearing->z() < 0.1) continue;
    ++compared;
    if (CameraModel::IncidenceAngle(*bearing) > 60.0 * kDeg) ++beyond_60;
    const Eigen::Vector2d ours = plane_convention ? unified_plane(*bearing) : perspective(*bearing);
    EXPECT_LT((ours - At(undistorted, i)).norm(), 1e-9 * (1.0 + ours.norm()))
        << pixels[i].transpose();
  }
  EXPECT_GT(compared, static_cast<int>(pixels.size()) / 3);
  EXPECT_GT(beyond_60, 100);
}

}  // namespace
}  // namespace mcoo
