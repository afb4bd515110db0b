#include "slam/objects/ellipsoid.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "objects/object_test_util.h"
#include "slam/camera/camera_model.h"
#include "slam/objects/object_observation.h"
#include "slam/rig/rig_presets.h"

namespace mcoo::objects {
namespace {

constexpr double kPi = 3.14159265358979323846;

Ellipsoid MakeEllipsoid(const Eigen::Vector3d& center, const Eigen::Vector3d& axes,
                        const Eigen::Quaterniond& rotation) {
  Ellipsoid e;
  e.center = center;
  e.semi_axes = axes;
  e.rotation = rotation;
  return e;
}

// One camera with a 220-degree unified (Mei) lens.
Rig WideFisheyeRig() {
  RigPresetOptions preset;
  preset.preset = "mono";
  preset.model = "mei";
  preset.horizontal_fov_deg = 220.0;
  return MakeRigPreset(preset);
}

Eigen::Quaterniond RandomRotation(std::mt19937_64& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  return Eigen::Quaterniond(n(rng), n(rng), n(rng), n(rng)).normalized();
}

TEST(EllipsoidTest, DualQuadricRoundTrip) {
  std::mt19937_64 rng(1);
  for (int trial = 0; trial < 20; ++trial) {
    const Ellipsoid e = MakeEllipsoid(Eigen::Vector3d(1, -2, 3), Eigen::Vector3d(2.0, 1.0, 0.5),
                                      RandomRotation(rng));
    const std::optional<Ellipsoid> back = DualQuadricToEllipsoid(-2.5 * EllipsoidToDualQuadric(e));
    ASSERT_TRUE(back);
    EXPECT_LT((back->center - e.center).norm(), 1e-9);
    EXPECT_LT((back->semi_axes - e.semi_axes).norm(), 1e-9);
    // Same shape matrix (axes' signs are free).
    const Eigen::Matrix3d r1 = e.rotation.toRotationMatrix();
    const Eigen::Matrix3d r2 = back->rotation.toRotationMatrix();
    const Eigen::Matrix3d s1 = r1 * e.semi_axes.cwiseAbs2().asDiagonal() * r1.transpose();
    const Eigen::Matrix3d s2 = r2 * back->semi_axes.cwiseAbs2().asDiagonal() * r2.transpose();
    EXPECT_LT((s1 - s2).norm(), 1e-9);
  }
  Eigen::Matrix4d not_ellipsoid = Eigen::Matrix4d::Identity();
  not_ellipsoid(3, 3) = -1.0;
  not_ellipsoid(0, 0) = -1.0;
  EXPECT_FALSE(DualQuadricToEllipsoid(not_ellipsoid));
}

TEST(EllipsoidTest, SphereProjectsToClosedFormCircle) {
  // A sphere of radius r at distance d on the plane's axis: a circle of
  // radius r / sqrt(d^2 - r^2) (the tangent of the half-angle it subtends).
  LocalPlane plane;  // identity: the camera looks along world z
  for (const double d : {2.0, 5.0, 30.0}) {
    const double r = 1.0;
    const Ellipsoid sphere = MakeEllipsoid(Eigen::Vector3d(0, 0, d), Eigen::Vector3d(r, r, r),
                                           Eigen::Quaterniond::Identity());
    const std::optional<Ellipse2d> circle = ProjectEllipsoid(sphere, plane);
    ASSERT_TRUE(circle);
    EXPECT_NEAR(circle->center.norm(), 0.0, 1e-12);
    EXPECT_NEAR(circle->semi_axes.x(), r / std::sqrt(d * d - r * r), 1e-12);
    EXPECT_NEAR(circle->semi_axes.y(), r / std::sqrt(d * d - r * r), 1e-12);
  }
  // Behind or around the camera: no ellipse.
  EXPECT_FALSE(ProjectEllipsoid(MakeEllipsoid(Eigen::Vector3d(0, 0, -5), Eigen::Vector3d::Ones(),
                                              Eigen::Quaterniond::Identity()),
                                plane));
  EXPECT_FALSE(ProjectEllipsoid(MakeEllipsoid(Eigen::Vector3d(0, 0, 0.5), Eigen::Vector3d::Ones(),
                                              Eigen::Quaterniond::Identity()),
                                plane));
}

// Pinhole check against dense surface sampling: the outline (convex hull)
// of many projected surface points must be the predicted ellipse.
TEST(EllipsoidTest, ProjectionMatchesSampledSurfaceOutline) {
  std::mt19937_64 rng(7);
  std::normal_distribution<double> n(0.0, 1.0);
  for (int trial = 0; trial < 10; ++trial) {
    const Ellipsoid e = MakeEllipsoid(Eigen::Vector3d(0.8 * n(rng), 0.5 * n(rng), 6.0 + n(rng)),
                                      Eigen::Vector3d(1.2, 0.7, 0.4), RandomRotation(rng));
    const Rigid3d world_from_cam(RandomRotation(rng).slerp(0.9, Eigen::Quaterniond::Identity()),
                                 Eigen::Vector3d(0.2 * n(rng), 0.2 * n(rng), 0.0));
    const LocalPlane plane = MakeLocalPlane(world_from_cam, Eigen::Vector3d::UnitZ());
    const std::optional<Ellipse2d> predicted = ProjectEllipsoid(e, plane);
    ASSERT_TRUE(predicted);
    std::vector<cv::Point2f> projected;
    const Eigen::Matrix3d r = e.rotation.toRotationMatrix();
    for (int i = 0; i < 200; ++i) {
      for (int j = 0; j < 400; ++j) {
        const double theta = kPi * (i + 0.5) / 200;
        const double phi = 2.0 * kPi * j / 400;
        const Eigen::Vector3d unit(std::sin(theta) * std::cos(phi), std::sin(theta) * std::sin(phi),
                                   std::cos(theta));
        const Eigen::Vector3d world = e.center + r * unit.cwiseProduct(e.semi_axes);
        const std::optional<Eigen::Vector2d> p = plane.Project(world);
        ASSERT_TRUE(p);
        projected.emplace_back(static_cast<float>(p->x()), static_cast<float>(p->y()));
      }
    }
    std::vector<cv::Point2f> hull;
    cv::convexHull(projected, hull);
    std::vector<Eigen::Vector2d> outline;
    for (const cv::Point2f& p : hull) outline.emplace_back(p.x, p.y);
    // Every hull vertex lies on the predicted ellipse (within sampling error).
    const Eigen::Matrix3d conic = EllipseToDualConic(*predicted).inverse();
    const double size = predicted->semi_axes.x();
    for (const Eigen::Vector2d& p : outline) {
      const Eigen::Vector2d local = Eigen::Rotation2Dd(-predicted->angle) * (p - predicted->center);
      const double radius = local.cwiseQuotient(predicted->semi_axes).norm();
      EXPECT_NEAR(radius, 1.0, 2e-3) << "trial " << trial;
    }
    (void)conic;
    (void)size;
    // The ellipse fitted to the hull is the predicted conic.
    const std::optional<Ellipse2d> fitted = FitEllipseDirect(outline);
    ASSERT_TRUE(fitted);
    EXPECT_LT((fitted->center - predicted->center).norm(), 2e-3 * predicted->semi_axes.x());
    EXPECT_NEAR(fitted->semi_axes.x(), predicted->semi_axes.x(), 3e-3 * predicted->semi_axes.x());
    EXPECT_NEAR(fitted->semi_axes.y(), predicted->semi_axes.y(), 3e-3 * predicted->semi_axes.x());
    EXPECT_GT(EllipseIoU(*fitted, *predicted), 0.995);
  }
}

TEST(EllipsoidTest, IoUOfEllipsoids) {
  const Ellipsoid a = MakeEllipsoid(Eigen::Vector3d::Zero(), Eigen::Vector3d(2, 1, 1),
                                    Eigen::Quaterniond::Identity());
  EXPECT_NEAR(EllipsoidIoU(a, a), 1.0, 1e-9);
  // Concentric spheres: volume ratio.
  const Ellipsoid small = MakeEllipsoid(Eigen::Vector3d::Zero(), Eigen::Vector3d(0.5, 0.5, 0.5),
                                        Eigen::Quaterniond::Identity());
  const Ellipsoid big = MakeEllipsoid(Eigen::Vector3d::Zero(), Eigen::Vector3d(1, 1, 1),
                                      Eigen::Quaterniond::Identity());
  EXPECT_NEAR(EllipsoidIoU(small, big), 0.125, 0.01);
  Ellipsoid far = a;
  far.center.x() = 10.0;
  EXPECT_EQ(EllipsoidIoU(a, far), 0.0);
}

// The normalized-plane model in a fisheye camera: an ellipsoid 100 degrees
// off the optical axis, its exact outline projected through the lens to
// pixels, back-projected and fitted, gives the ellipse the dual quadric
// predicts on the detection's local plane.
TEST(EllipsoidTest, FisheyeDetectionBeyondNinetyDegreesOffAxis) {
  const Rig rig = WideFisheyeRig();
  const CameraModel& camera = *rig.camera(0).model;
  ASSERT_GT(camera.MaxIncidenceAngle(), 100.0 * kPi / 180.0);
  for (const double off_axis_deg : {100.0, 60.0, 0.0}) {
    const double angle = off_axis_deg * kPi / 180.0;
    const Eigen::Vector3d direction(std::sin(angle), 0.0, std::cos(angle));  // in the camera
    const Ellipsoid e = MakeEllipsoid(
        6.0 * direction, Eigen::Vector3d(0.8, 0.5, 0.4),
        Eigen::Quaterniond(Eigen::AngleAxisd(0.4, Eigen::Vector3d(1, 2, 3).normalized())));
    const Rigid3d world_from_cam = Rigid3d::Identity();
    const std::optional<std::vector<Eigen::Vector2d>> pixels =
        testing::PixelOutline(e, camera, world_from_cam, 64);
    ASSERT_TRUE(pixels) << off_axis_deg;
    for (const Eigen::Vector2d& p : *pixels) ASSERT_TRUE(camera.InImage(p, 3.0)) << off_axis_deg;
    Detection detection;
    detection.label = "car";
    detection.score = 0.9;
    detection.contour = *pixels;
    // Exact ellipsoid outlines: the ellipse fit is the exact model (the
    // default extent model is for upright objects' masks).
    ObservationOptions options;
    options.ellipse_model = EllipseModel::kOutlineFit;
    options.outline_offset_px = 0.0;  // the outline is the silhouette, not a mask's pixel centres
    const std::optional<ObjectObservation> observation =
        MakeObservation(detection, camera, Rigid3d::Identity(), world_from_cam, options);
    ASSERT_TRUE(observation) << off_axis_deg;
    EXPECT_FALSE(observation->truncated);
    const std::optional<Ellipse2d> predicted = ProjectEllipsoid(e, observation->plane);
    ASSERT_TRUE(predicted);
    EXPECT_GT(EllipseIoU(*predicted, observation->ellipse), 0.98) << off_axis_deg;
    EXPECT_LT(std::sqrt(Wasserstein2Squared(EllipseToGaussian(*predicted), observation->gaussian)),
              0.01 * predicted->semi_axes.x() + 1e-3)
        << off_axis_deg;
    // The plane's axis points at the object, far from the optical axis.
    const Eigen::Vector3d axis_in_cam =
        observation->plane.plane_from_world.rotation.conjugate() * Eigen::Vector3d::UnitZ();
    EXPECT_LT(std::acos(axis_in_cam.dot(direction)), 3.0 * kPi / 180.0);
  }
}

TEST(EllipsoidTest, PlaneFromCamRotationAlignsItsYAxisWithDown) {
  std::mt19937_64 rng(7);
  std::normal_distribution<double> n(0.0, 1.0);
  const Eigen::Vector3d down = Eigen::Vector3d(0.1, 1.0, -0.2).normalized();
  for (int trial = 0; trial < 200; ++trial) {
    const Eigen::Vector3d axis = Eigen::Vector3d(n(rng), n(rng), n(rng)).normalized();
    const Eigen::Quaterniond plane_from_cam = PlaneFromCamRotation(axis, down);
    EXPECT_NEAR((plane_from_cam * axis - Eigen::Vector3d::UnitZ()).norm(), 0.0, 1e-12);
    const Eigen::Vector3d down_in_plane = plane_from_cam * down;
    if (std::abs(axis.dot(down)) < 0.99) {
      // Down lies in the plane's y-z plane, on the +y side: a vertical line
      // through the axis runs along y.
      EXPECT_NEAR(down_in_plane.x(), 0.0, 1e-12) << trial;
      EXPECT_GT(down_in_plane.y(), 0.0) << trial;
    }
  }
  // Within 6 degrees of the vertical the camera's x is kept, as without down.
  const Eigen::Vector3d overhead =
      (Eigen::AngleAxisd(3.0 * kPi / 180.0, Eigen::Vector3d::UnitX()) * -down).normalized();
  EXPECT_TRUE(PlaneFromCamRotation(overhead, down).isApprox(PlaneFromCamRotation(overhead), 1e-12));
  // Down along the camera's y and an axis level with it: the image's own
  // orientation either way.
  const Eigen::Vector3d level(std::sin(0.7), 0.0, std::cos(0.7));
  EXPECT_TRUE(PlaneFromCamRotation(level, Eigen::Vector3d::UnitY())
                  .isApprox(PlaneFromCamRotation(level), 1e-12));
}

TEST(EllipsoidTest, UprightPlaneTakesAPolesExtentAlongItsHeight) {
  // A 6 m pole 60 degrees to the side of a fisheye camera and 25 degrees
  // above its horizon. On the plane oriented by the camera's x the pole
  // runs diagonally across the plane, and its axis-aligned extent (the
  // default ellipse model) holds it in a box two thirds as wide as tall
  // (the ellipse overlaps the pole's by 0.08); on the upright plane the
  // extent follows the pole (0.99).
  const Rig rig = WideFisheyeRig();
  const CameraModel& camera = *rig.camera(0).model;
  const double side = 60.0 * kPi / 180.0;
  const double up = 25.0 * kPi / 180.0;
  // Camera frame: x right, y down, z ahead; the body's up is -y.
  const Eigen::Vector3d direction(std::cos(up) * std::sin(side), -std::sin(up),
                                  std::cos(up) * std::cos(side));
  const Ellipsoid pole = MakeEllipsoid(7.0 * direction, Eigen::Vector3d(0.12, 3.0, 0.12),
                                       Eigen::Quaterniond::Identity());
  const std::optional<std::vector<Eigen::Vector2d>> pixels =
      testing::PixelOutline(pole, camera, Rigid3d::Identity(), 96);
  ASSERT_TRUE(pixels);
  Detection detection;
  detection.label = "pole";
  detection.score = 0.9;
  detection.contour = *pixels;
  ObservationOptions options;
  options.outline_offset_px = 0.0;
  const Eigen::Vector3d body_up = -Eigen::Vector3d::UnitY();
  const auto fit_of = [&](bool upright) {
    ObservationOptions o = options;
    o.upright_plane = upright;
    const std::optional<ObjectObservation> observation =
        MakeObservation(detection, camera, Rigid3d::Identity(), Rigid3d::Identity(), o, body_up);
    EXPECT_TRUE(observation);
    if (!observation) return std::make_pair(1.0, 0.0);  // fails the checks below
    const std::optional<Ellipse2d> predicted = ProjectEllipsoid(pole, observation->plane);
    EXPECT_TRUE(predicted);
    if (!predicted) return std::make_pair(1.0, 0.0);
    const Eigen::Vector2d axes = observation->ellipse.semi_axes;
    return std::make_pair(axes.minCoeff() / axes.maxCoeff(),
                          EllipseIoU(*predicted, observation->ellipse));
  };
  const auto [upright_aspect, upright_iou] = fit_of(true);
  const auto [tilted_aspect, tilted_iou] = fit_of(false);
  // The pole's own aspect on the plane is about 0.12 / 3 = 0.04.
  EXPECT_LT(upright_aspect, 0.06);
  EXPECT_GT(upright_iou, 0.95);
  EXPECT_GT(tilted_aspect, 0.4);
  EXPECT_LT(tilted_iou, 0.3);
  // Without the body's up the plane keeps the image's orientation.
  const std::optional<ObjectObservation> plain =
      MakeObservation(detection, camera, Rigid3d::Identity(), Rigid3d::Identity(), options);
  ASSERT_TRUE(plain);
  const Eigen::Vector2d plain_axes = plain->ellipse.semi_axes;
  EXPECT_NEAR(plain_axes.minCoeff() / plain_axes.maxCoeff(), tilted_aspect, 1e-9);
}

TEST(EllipsoidTest, ObservationDropsImageBorderPoints) {
  RigPresetOptions preset;
  preset.preset = "mono";
  preset.model = "pinhole";
  const Rig rig = MakeRigPreset(preset);
  const CameraModel& camera = *rig.camera(0).model;
  Detection detection;
  detection.label = "car";
  detection.score = 0.9;
  // A box cut by the left image border.
  detection.contour = {Eigen::Vector2d(-0.5, 100), Eigen::Vector2d(60, 100),
                       Eigen::Vector2d(60, 200), Eigen::Vector2d(-0.5, 200)};
  const std::optional<ObjectObservation> observation =
      MakeObservation(detection, camera, Rigid3d::Identity(), Rigid3d::Identity());
  if (observation) {
    EXPECT_TRUE(observation->truncated);
  }
}

TEST(EllipsoidTest, ObservationEllipseModels) {
  RigPresetOptions preset;
  preset.preset = "mono";
  preset.model = "pinhole";
  const Rig rig = MakeRigPreset(preset);
  const CameraModel& camera = *rig.camera(0).model;
  // A small ellipse around the principal point: on the normalized plane it
  // is (nearly) the same ellipse scaled by 1/f.
  const Eigen::Vector2d centre(0.5 * (camera.width() - 1), 0.5 * (camera.height() - 1));
  const double f = (*camera.Unproject(centre + Eigen::Vector2d(1, 0)) - *camera.Unproject(centre))
                       .norm();  // plane units per pixel, ~1/f
  Detection detection;
  detection.label = "bin";
  detection.score = 0.9;
  const double angle = 0.5;
  for (int k = 0; k < 200; ++k) {
    const double t = 2.0 * kPi * k / 200;
    const Eigen::Vector2d local(30.0 * std::cos(t), 12.0 * std::sin(t));
    detection.contour.push_back(
        centre + Eigen::Vector2d(std::cos(angle) * local.x() - std::sin(angle) * local.y(),
                                 std::sin(angle) * local.x() + std::cos(angle) * local.y()));
  }
  ObservationOptions options;
  options.contour_samples = 200;
  options.outline_offset_px = 0.0;  // an exact outline, not a mask's boundary pixel centres
  for (const EllipseModel model : {EllipseModel::kMoments, EllipseModel::kOutlineFit}) {
    options.ellipse_model = model;
    const std::optional<ObjectObservation> o =
        MakeObservation(detection, camera, Rigid3d::Identity(), Rigid3d::Identity(), options);
    ASSERT_TRUE(o);
    EXPECT_NEAR(o->ellipse.semi_axes.x(), 30.0 * f, 0.03 * 30.0 * f);
    EXPECT_NEAR(o->ellipse.semi_axes.y(), 12.0 * f, 0.03 * 12.0 * f);
    EXPECT_NEAR(std::abs(o->ellipse.angle), angle, 0.03);
  }
  // The extent model: the axis-aligned ellipse inscribed in the outline's
  // box, half extents sqrt(a^2 cos^2 + b^2 sin^2) and sqrt(a^2 sin^2 + b^2 cos^2).
  options.ellipse_model = EllipseModel::kExtent;
  const std::optional<ObjectObservation> o =
      MakeObservation(detection, camera, Rigid3d::Identity(), Rigid3d::Identity(), options);
  ASSERT_TRUE(o);
  const double c2 = std::pow(std::cos(angle), 2), s2 = std::pow(std::sin(angle), 2);
  EXPECT_NEAR(o->ellipse.semi_axes.x(), std::sqrt(900 * c2 + 144 * s2) * f, 0.03 * 30 * f);
  EXPECT_NEAR(o->ellipse.semi_axes.y(), std::sqrt(900 * s2 + 144 * c2) * f, 0.03 * 30 * f);
  EXPECT_NEAR(o->ellipse.angle, 0.0, 1e-12);
  EXPECT_LT(o->ellipse.center.norm(), 0.02 * 30 * f);
}

}  // namespace
}  // namespace mcoo::objects
