#pragma once

// Helpers shared by the object tests: ground-truth outlines of ellipsoids
// computed without the dual-quadric algebra under test.

#include <cmath>
#include <optional>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "graph/geometry/rigid3.h"
#include "slam/camera/camera_model.h"
#include "slam/objects/ellipsoid.h"

namespace mcoo::objects::testing {

// The contour generator of an ellipsoid seen from `eye` (world): the points
// where rays from the eye touch the surface. In the ellipsoid's unit-sphere
// coordinates the eye is at p (|p| > 1) and the tangent points form the
// circle {x : x.p = 1, |x| = 1}; the affine map back to the world preserves
// tangency. Empty when the eye is inside (or on) the ellipsoid.
inline std::vector<Eigen::Vector3d> ContourGenerator(const Ellipsoid& ellipsoid,
                                                     const Eigen::Vector3d& eye, int count) {
  const Eigen::Matrix3d rotation = ellipsoid.rotation.toRotationMatrix();
  const Eigen::Vector3d p =
      (rotation.transpose() * (eye - ellipsoid.center)).cwiseQuotient(ellipsoid.semi_axes);
  const double norm2 = p.squaredNorm();
  std::vector<Eigen::Vector3d> points;
  if (norm2 <= 1.0 + 1e-9) return points;
  const Eigen::Vector3d center = p / norm2;
  const double radius = std::sqrt(1.0 - 1.0 / norm2);
  const Eigen::Vector3d axis = p.normalized();
  Eigen::Vector3d u = axis.unitOrthogonal();
  const Eigen::Vector3d v = axis.cross(u);
  for (int k = 0; k < count; ++k) {
    const double t = 2.0 * 3.14159265358979323846 * k / count;
    const Eigen::Vector3d unit = center + radius * (std::cos(t) * u + std::sin(t) * v);
    points.push_back(ellipsoid.center + rotation * unit.cwiseProduct(ellipsoid.semi_axes));
  }
  return points;
}

// The ellipsoid's outline in a camera's image as a pixel polygon; nullopt
// when some outline point does not project validly.
inline std::optional<std::vector<Eigen::Vector2d>> PixelOutline(const Ellipsoid& ellipsoid,
                                                                const CameraModel& camera,
                                                                const Rigid3d& world_from_cam,
                                                                int count = 64) {
  const std::vector<Eigen::Vector3d> rim =
      ContourGenerator(ellipsoid, world_from_cam.translation, count);
  if (rim.empty()) return std::nullopt;
  const Rigid3d cam_from_world = world_from_cam.Inverse();
  std::vector<Eigen::Vector2d> pixels;
  for (const Eigen::Vector3d& point : rim) {
    const std::optional<Eigen::Vector2d> pixel = camera.Project(cam_from_world * point);
    if (!pixel) return std::nullopt;
    pixels.push_back(*pixel);
  }
  return pixels;
}

}  // namespace mcoo::objects::testing
