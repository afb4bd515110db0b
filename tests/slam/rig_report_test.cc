#include "slam/rig/rig_report.h"

#include <cmath>

#include <gtest/gtest.h>

#include "graph/util/error.h"

namespace mcoo {
namespace {

constexpr double kPi = 3.14159265358979323846;

RigCamera MakeCamera(const std::string& name, std::unique_ptr<CameraModel> model,
                     const Eigen::Vector3d& axis_in_body, const Eigen::Vector3d& position) {
  RigCamera camera;
  camera.name = name;
  camera.model = std::move(model);
  // Camera z along `axis_in_body`, camera y pointing down (-z of the body).
  const Eigen::Vector3d z = axis_in_body.normalized();
  const Eigen::Vector3d y = -Eigen::Vector3d::UnitZ();
  const Eigen::Vector3d x = y.cross(z);
  Eigen::Matrix3d body_from_cam_rotation;
  body_from_cam_rotation << x, y, z;
  camera.body_from_cam = Rigid3d(Eigen::Quaterniond(body_from_cam_rotation), position);
  return camera;
}

std::unique_ptr<CameraModel> Pinhole(int width, int height, double focal) {
  return CreateCameraModel(ProjectionType::kPinhole, DistortionType::kNone, width, height,
                           {focal, focal, width / 2.0 - 0.5, height / 2.0 - 0.5}, {});
}

std::unique_ptr<CameraModel> Fisheye() {
  // Equidistant with f = 160 px over 640x480: the inscribed circle reaches
  // 240 / 160 rad = 86 degrees vertically, the corners ~143 degrees.
  return CreateCameraModel(ProjectionType::kPinhole, DistortionType::kEquidistant, 640, 480,
                           {160.0, 160.0, 319.5, 239.5}, {0.0, 0.0, 0.0, 0.0});
}

TEST(RigReport, PinholeFovAndSolidAngleMatchClosedForm) {
  Rig rig({MakeCamera("front", Pinhole(640, 480, 320.0), Eigen::Vector3d::UnitX(),
                      Eigen::Vector3d::Zero())});
  RigReportOptions options;
  options.sphere_samples = 200000;
  const RigReport report = ComputeRigReport(rig, options);
  ASSERT_EQ(report.cameras.size(), 1u);
  const CameraReport& camera = report.cameras[0];
  const double half_h = std::atan(320.0 / 320.0);
  const double half_v = std::atan(240.0 / 320.0);
  EXPECT_NEAR(camera.horizontal_fov_deg, 2 * half_h * 180 / kPi, 0.05);
  EXPECT_NEAR(camera.vertical_fov_deg, 2 * half_v * 180 / kPi, 0.05);
  // Solid angle of a rectangular pyramid: 4 asin(sin(a) sin(b)).
  const double expected_sr = 4.0 * std::asin(std::sin(half_h) * std::sin(half_v));
  EXPECT_NEAR(camera.solid_angle_sr, expected_sr, 0.01 * expected_sr);
  EXPECT_NEAR(report.sphere_coverage, expected_sr / (4 * kPi), 0.002);
  EXPECT_TRUE(camera.optical_axis_in_body.isApprox(Eigen::Vector3d::UnitX(), 1e-12));
}

TEST(RigReport, SurroundFisheyeRigOverlapsAndCoversTheHorizon) {
  Rig rig({MakeCamera("front", Fisheye(), Eigen::Vector3d::UnitX(), Eigen::Vector3d(2, 0, 1.5)),
           MakeCamera("left", Fisheye(), Eigen::Vector3d::UnitY(), Eigen::Vector3d(1, 1, 1.5)),
           MakeCamera("back", Fisheye(), -Eigen::Vector3d::UnitX(), Eigen::Vector3d(-1, 0, 1.5)),
           MakeCamera("right", Fisheye(), -Eigen::Vector3d::UnitY(), Eigen::Vector3d(1, -1, 1.5))});
  const RigReport report = ComputeRigReport(rig);
  ASSERT_EQ(report.pairs.size(), 6u);
  // 640 px / 160 px = 4 rad of horizontal FOV = 229 degrees.
  EXPECT_NEAR(report.cameras[0].horizontal_fov_deg, 4.0 * 180 / kPi, 0.1);
  EXPECT_GT(report.cameras[0].max_fov_deg, 180.0);
  for (const CameraPairReport& pair : report.pairs) {
    // Neighbours (90 degrees apart) and opposite cameras (180 apart) all
    // overlap with FOVs beyond 180 degrees.
    EXPECT_TRUE(pair.overlapping) << pair.first << "-" << pair.second;
    EXPECT_TRUE(pair.metric_triangulation);
    EXPECT_GT(pair.baseline_m, 1.0);
  }
  EXPECT_TRUE(report.has_metric_pair);
  EXPECT_GT(report.sphere_coverage, 0.9);
  // Neighbours overlap more than opposite cameras.
  EXPECT_GT(report.pairs[0].overlap_sr, report.pairs[1].overlap_sr);  // front-left vs front-back
}

TEST(RigReport, OppositeNarrowCamerasDoNotOverlap) {
  Rig rig({MakeCamera("front", Pinhole(640, 480, 320.0), Eigen::Vector3d::UnitX(),
                      Eigen::Vector3d(1, 0, 0)),
           MakeCamera("back", Pinhole(640, 480, 320.0), -Eigen::Vector3d::UnitX(),
                      Eigen::Vector3d(-1, 0, 0))});
  const RigReport report = ComputeRigReport(rig);
  ASSERT_EQ(report.pairs.size(), 1u);
  EXPECT_FALSE(report.pairs[0].overlapping);
  EXPECT_DOUBLE_EQ(report.pairs[0].overlap_sr, 0.0);
  EXPECT_NEAR(report.pairs[0].axis_angle_deg, 180.0, 1e-9);
  EXPECT_FALSE(report.has_metric_pair);
  ASSERT_FALSE(report.warnings.empty());
}

TEST(RigReport, StereoPairIsMetric) {
  Rig rig({MakeCamera("left", Pinhole(640, 480, 400.0), Eigen::Vector3d::UnitX(),
                      Eigen::Vector3d(0, 0.25, 0)),
           MakeCamera("right", Pinhole(640, 480, 400.0), Eigen::Vector3d::UnitX(),
                      Eigen::Vector3d(0, -0.25, 0))});
  const RigReport report = ComputeRigReport(rig);
  EXPECT_NEAR(report.pairs[0].baseline_m, 0.5, 1e-12);
  EXPECT_NEAR(report.pairs[0].overlap_fraction, 1.0, 1e-9);  // directions at infinity
  EXPECT_TRUE(report.pairs[0].metric_triangulation);
}

TEST(RigReport, RejectsBadOptions) {
  RigReportOptions options;
  options.sphere_samples = 10;
  EXPECT_THROW(options.Check(), InputError);
  options = {};
  options.min_overlap_sr = std::nan("");
  EXPECT_THROW(options.Check(), InputError);
}

}  // namespace
}  // namespace mcoo
