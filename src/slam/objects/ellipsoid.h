#pragma once

#include <optional>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "graph/geometry/rigid3.h"
#include "slam/objects/ellipse.h"

namespace mcoo::objects {

// An object landmark: an ellipsoid {x : (x - c)^T R diag(a,b,c)^-2 R^T (x - c) <= 1}.
struct Ellipsoid {
  Eigen::Vector3d center = Eigen::Vector3d::Zero();              // world
  Eigen::Quaterniond rotation = Eigen::Quaterniond::Identity();  // world_from_object
  Eigen::Vector3d semi_axes = Eigen::Vector3d::Ones();           // along the object's x, y, z

  double Volume() const;
  // Finite centre and rotation, positive finite semi-axes.
  bool Valid() const;
  // True when `point` (world) lies inside or on the ellipsoid.
  bool Contains(const Eigen::Vector3d& point) const;
};

// The dual quadric Q* = H diag(a^2, b^2, c^2, -1) H^T with H = [R c; 0 1],
// normalized so that Q*(3,3) = -1.
Eigen::Matrix4d EllipsoidToDualQuadric(const Ellipsoid& ellipsoid);
// The ellipsoid of a dual quadric (any non-zero scale); nullopt when it is
// not a real ellipsoid (the shape block not positive definite).
std::optional<Ellipsoid> DualQuadricToEllipsoid(const Eigen::Matrix4d& dual_quadric);

// A normalized image plane of one observation: the plane z = 1 of a frame
// whose z axis is the detection's mean bearing. A point X projects to
// (x/z, y/z) of plane_from_world * X, so P = [R|t] of plane_from_world is
// the projection matrix of the dual conic C* = P Q* P^T.
struct LocalPlane {
  Rigid3d plane_from_world;

  // The projection matrix P = [R|t].
  Eigen::Matrix<double, 3, 4> ProjectionMatrix() const { return plane_from_world.ToMatrix3x4(); }
  // (x/z, y/z) of the point in the plane frame; nullopt at or behind z = min_z.
  std::optional<Eigen::Vector2d> Project(const Eigen::Vector3d& point_in_world,
                                         double min_z = 1e-6) const;
};

// The rotation plane_from_cam whose z axis is `axis_in_cam` (normalized
// inside). Without `down_in_cam` the x axis is kept as close as possible to
// the camera's x, so that plane coordinates keep the image's orientation.
// With it (the body's down in the camera frame), the y axis is that down
// direction made orthogonal to z: a vertical line through the axis lies
// along the plane's y, however far off the optical axis and above or below
// the horizon the detection is (with the camera's x orthogonalized against
// a bearing 60 degrees to the side and 25 up, a pole runs diagonally across
// the plane, and an axis-aligned extent holds it in a box two thirds as wide
// as tall). When the axis is within 6 degrees of the vertical the camera's x
// is kept.
Eigen::Quaterniond PlaneFromCamRotation(const Eigen::Vector3d& axis_in_cam,
                                        const std::optional<Eigen::Vector3d>& down_in_cam = {});

// The local plane of a camera at world_from_cam looking along `axis_in_cam`.
LocalPlane MakeLocalPlane(const Rigid3d& world_from_cam, const Eigen::Vector3d& axis_in_cam);

// The dual conic P Q* P^T of an ellipsoid on a local plane, normalized to
// C*(2,2) = -1, and its ellipse. nullopt when the ellipsoid is not entirely
// in front of the plane's origin (its outline is not an ellipse there).
std::optional<Eigen::Matrix3d> ProjectEllipsoidDualConic(const Ellipsoid& ellipsoid,
                                                         const LocalPlane& plane);
std::optional<Ellipse2d> ProjectEllipsoid(const Ellipsoid& ellipsoid, const LocalPlane& plane);

// The 3-D IoU of two ellipsoids, deterministic and symmetric. The
// intersection volume is integrated over the smaller ellipsoid (both, on a
// volume tie) with exact inner integrals: along `samples` chords parallel to
// its third axis, through quasi-random (sunflower) points of its
// cross-section, the overlap of the chord with the other ellipsoid is solved
// in closed form. The result is exact (up to rounding) when one ellipsoid
// contains the other or they are disjoint; otherwise the error is about
// 1e-3 at 4096 samples. Degenerate (non-positive or non-finite) axes give 0.
double EllipsoidIoU(const Ellipsoid& first, const Ellipsoid& second, int samples = 4096);

}  // namespace mcoo::objects
