// Triangulation of bearings: exactness, noise, and the quality checks.
#include <cmath>
#include <random>
#include <vector>

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include "graph/util/error.h"
#include "slam/geometry/bearing_residual.h"
#include "slam/geometry/bearing_scene.h"
#include "slam/geometry/triangulation.h"

namespace mcoo {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDegrees = kPi / 180.0;

// Rays from every camera of every body pose that sees the point within
// `max_incidence_deg`, bearings perturbed by `noise_rad`.
std::vector<BearingRay> Observe(const std::vector<Rigid3d>& body_from_cam,
                                const std::vector<Rigid3d>& world_from_body,
                                const Eigen::Vector3d& point, double max_incidence_deg,
                                double noise_rad, std::mt19937_64* rng) {
  std::vector<BearingRay> rays;
  for (const Rigid3d& pose : world_from_body) {
    for (const CameraView& view : ViewsOfPoint(body_from_cam, pose, point, max_incidence_deg)) {
      rays.push_back(BearingRay{pose, body_from_cam[view.camera],
                                PerturbBearing(view.bearing_in_cam, noise_rad, rng)});
    }
  }
  return rays;
}

TEST(GeometryTriangulation, ExactWithoutNoiseAcrossKeyframesAndCameras) {
  std::mt19937_64 rng(1);
  const std::vector<Rigid3d> rig = SurroundRigBodyFromCam(4, 0.6, 0.0);
  const std::vector<Rigid3d> poses = {
      Rigid3d::Identity(),
      Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(0.2, Eigen::Vector3d::UnitZ())),
              Eigen::Vector3d(1.5, 0.3, 0.0))};
  int beyond_90 = 0;
  int tested = 0;
  for (const Eigen::Vector3d& point :
       RandomPointsInShell(Eigen::Vector3d::Zero(), 2.0, 15.0, 200, &rng)) {
    const std::vector<BearingRay> rays = Observe(rig, poses, point, 110.0, 0.0, &rng);
    if (rays.size() < 2) continue;
    for (const BearingRay& ray : rays) beyond_90 += ray.bearing_in_cam.z() < 0.0 ? 1 : 0;
    TriangulationOptions options;
    options.min_parallax_deg = 0.5;
    TriangulationFailure failure = TriangulationFailure::kNone;
    const std::optional<TriangulatedPoint> result = TriangulateBearings(options, rays, &failure);
    if (!result) {
      // Without noise the only legitimate failure is a small parallax.
      EXPECT_EQ(failure, TriangulationFailure::kLowParallax);
      continue;
    }
    ++tested;
    EXPECT_LT((result->point_in_world - point).norm(), 1e-9 * point.norm());
    EXPECT_LT(result->max_error_deg, 1e-7);
    EXPECT_GE(result->parallax_deg, 0.5);
    const std::optional<Eigen::Vector3d> midpoint = TriangulateMidpoint(rays);
    ASSERT_TRUE(midpoint);
    EXPECT_LT((*midpoint - point).norm(), 1e-9 * point.norm());
  }
  EXPECT_GT(tested, 150);
  EXPECT_GT(beyond_90, 20);
}

TEST(GeometryTriangulation, OverlappingCamerasOfOneMultiFrameGiveMetricDepth) {
  // Front and left cameras with 110-degree half fields overlap around the
  // front-left diagonal (0.85 m baseline); the point is about 50 degrees off
  // both optical axes and outside the back and right cameras' fields.
  const std::vector<Rigid3d> rig = SurroundRigBodyFromCam(4, 0.6, 0.0);
  const Eigen::Vector3d point(4.0, 4.0, 0.5);
  std::mt19937_64 rng(2);
  const std::vector<BearingRay> rays = Observe(rig, {Rigid3d::Identity()}, point, 110.0, 0.0, &rng);
  ASSERT_EQ(rays.size(), 2u);
  const std::optional<TriangulatedPoint> result = TriangulateBearings(TriangulationOptions(), rays);
  ASSERT_TRUE(result);
  EXPECT_LT((result->point_in_world - point).norm(), 1e-9);
  // The parallax is the angle between the two camera centres seen from the point.
  EXPECT_NEAR(result->parallax_deg,
              AngleDeg(point - rig[0].translation, point - rig[1].translation), 1e-9);
}

TEST(GeometryTriangulation, NoisyBearingsGiveSmallErrors) {
  std::mt19937_64 rng(3);
  const std::vector<Rigid3d> rig = SurroundRigBodyFromCam(4, 0.6, 0.0);
  std::vector<Rigid3d> poses;
  for (int i = 0; i < 4; ++i) {
    poses.emplace_back(Eigen::Quaterniond(Eigen::AngleAxisd(0.05 * i, Eigen::Vector3d::UnitZ())),
                       Eigen::Vector3d(1.0 * i, 0.0, 0.0));
  }
  const double noise = 1.0 / 400.0;
  int accepted = 0;
  double squared_error_sum = 0.0;
  for (const Eigen::Vector3d& point :
       RandomPointsInShell(Eigen::Vector3d(1.5, 0.0, 0.0), 3.0, 8.0, 100, &rng)) {
    const std::vector<BearingRay> rays = Observe(rig, poses, point, 100.0, noise, &rng);
    TriangulationOptions options;
    options.max_error_deg = 5.0 * noise / kDegrees;
    const std::optional<TriangulatedPoint> result = TriangulateBearings(options, rays);
    if (!result) continue;
    ++accepted;
    squared_error_sum += (result->point_in_world - point).squaredNorm();
    EXPECT_LE(result->rms_error_deg, result->max_error_deg);
  }
  EXPECT_GT(accepted, 90);
  // 0.14 degree noise, baselines of metres, depths up to 8 m: centimetres.
  EXPECT_LT(std::sqrt(squared_error_sum / accepted), 0.05);
}

TEST(GeometryTriangulation, RejectsLowParallax) {
  const Rigid3d body_from_cam = Rigid3d::Identity();
  const Eigen::Vector3d point(0.0, 0.0, 100.0);
  const Rigid3d second(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0.5, 0.0, 0.0));
  const std::vector<BearingRay> rays = {
      {Rigid3d::Identity(), body_from_cam, point.normalized()},
      {second, body_from_cam, (point - second.translation).normalized()}};
  TriangulationFailure failure = TriangulationFailure::kNone;
  EXPECT_FALSE(TriangulateBearings(TriangulationOptions(), rays, &failure));
  EXPECT_EQ(failure, TriangulationFailure::kLowParallax);
  // Accepted once the minimum parallax is below the 0.29 degrees of this pair.
  TriangulationOptions options;
  options.min_parallax_deg = 0.2;
  const std::optional<TriangulatedPoint> result = TriangulateBearings(options, rays, &failure);
  ASSERT_TRUE(result);
  EXPECT_EQ(failure, TriangulationFailure::kNone);
  EXPECT_LT((result->point_in_world - point).norm(), 1e-6);
  // Identical rays have no parallax at all.
  EXPECT_FALSE(TriangulateMidpoint({rays[0], rays[0]}));
}

TEST(GeometryTriangulation, RejectsPointsBehindARay) {
  const Eigen::Vector3d point(1.0, 2.0, 5.0);
  const Rigid3d second(Eigen::Quaterniond::Identity(), Eigen::Vector3d(2.0, 0.0, 0.0));
  // The second bearing points away from the point: the lines still meet at
  // the point, but it lies behind that ray.
  std::vector<BearingRay> rays = {
      {Rigid3d::Identity(), Rigid3d::Identity(), point.normalized()},
      {second, Rigid3d::Identity(), -(point - second.translation).normalized()}};
  TriangulationFailure failure = TriangulationFailure::kNone;
  EXPECT_FALSE(TriangulateBearings(TriangulationOptions(), rays, &failure));
  EXPECT_EQ(failure, TriangulationFailure::kBehindCamera);
  EXPECT_EQ(TriangulationFailureName(failure), "behind camera");

  // Two diverging fisheye rays (both beyond 90 degrees, z < 0) whose lines
  // meet in front of the cameras' image planes but behind both rays.
  rays = {{Rigid3d::Identity(), Rigid3d::Identity(), Eigen::Vector3d(-1.0, 0.0, -1.0).normalized()},
          {second, Rigid3d::Identity(), Eigen::Vector3d(1.0, 0.0, -1.0).normalized()}};
  EXPECT_FALSE(TriangulateBearings(TriangulationOptions(), rays, &failure));
  EXPECT_EQ(failure, TriangulationFailure::kBehindCamera);
  // The same lines, rays pointing at the meeting point from behind the
  // image planes: accepted.
  rays[0].bearing_in_cam = Eigen::Vector3d(1.0, 0.0, -1.0).normalized();
  rays[1].bearing_in_cam = Eigen::Vector3d(-1.0, 0.0, -1.0).normalized();
  const std::optional<TriangulatedPoint> result =
      TriangulateBearings(TriangulationOptions(), rays, &failure);
  ASSERT_TRUE(result);
  EXPECT_LT((result->point_in_world - Eigen::Vector3d(1.0, 0.0, -1.0)).norm(), 1e-9);
  EXPECT_NEAR(result->parallax_deg, 90.0, 1e-6);
}

TEST(GeometryTriangulation, RejectsLargeAngularErrors) {
  std::mt19937_64 rng(4);
  const Eigen::Vector3d point(0.5, -0.3, 6.0);
  std::vector<BearingRay> rays;
  for (int i = 0; i < 3; ++i) {
    const Rigid3d pose(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0.7 * i, 0.0, 0.0));
    rays.push_back({pose, Rigid3d::Identity(), (point - pose.translation).normalized()});
  }
  // One ray off by 3 degrees cannot be explained within 0.5 degrees.
  rays[1].bearing_in_cam =
      Eigen::AngleAxisd(3.0 * kDegrees, Eigen::Vector3d::UnitY()) * rays[1].bearing_in_cam;
  TriangulationFailure failure = TriangulationFailure::kNone;
  EXPECT_FALSE(TriangulateBearings(TriangulationOptions(), rays, &failure));
  EXPECT_EQ(failure, TriangulationFailure::kLargeError);
  TriangulationOptions loose;
  loose.max_error_deg = 5.0;
  const std::optional<TriangulatedPoint> result = TriangulateBearings(loose, rays, &failure);
  ASSERT_TRUE(result);
  EXPECT_GT(result->max_error_deg, 0.5);
}

TEST(GeometryTriangulation, NeedsTwoRaysAndValidOptions) {
  TriangulationFailure failure = TriangulationFailure::kNone;
  EXPECT_FALSE(TriangulateBearings(
      TriangulationOptions(),
      {{Rigid3d::Identity(), Rigid3d::Identity(), Eigen::Vector3d::UnitZ()}}, &failure));
  EXPECT_EQ(failure, TriangulationFailure::kTooFewRays);
  TriangulationOptions options;
  options.min_parallax_deg = -1.0;
  try {
    options.Check();
    ADD_FAILURE() << "expected InputError";
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.what()).find("min_parallax_deg"), std::string::npos);
  }
}

}  // namespace
}  // namespace mcoo
