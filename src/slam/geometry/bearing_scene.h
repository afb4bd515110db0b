#pragma once

#include <random>
#include <vector>

#include <Eigen/Core>

#include "graph/geometry/rigid3.h"

namespace mcoo {

// Small synthetic building blocks for the geometry estimators' tests and
// benchmarks: a surround rig and noisy bearings, no lens model involved.

// Extrinsics (body_from_cam) of `cameras` cameras spread evenly in yaw around
// the body z axis (body: x forward, y left, z up), the first one facing
// forward, then turning left (front, left, back, right for four). Each sits
// `radius_m` from the body origin, raised by `height_m`, and looks outwards
// with the usual camera axes: z optical axis, x right, y down.
std::vector<Rigid3d> SurroundRigBodyFromCam(int cameras, double radius_m, double height_m = 0.0);

// The rotation whose camera frame (z forward, x right, y down) looks along
// `forward` with its y axis as close as possible to `down` (both in the
// parent frame; they must not be parallel).
Eigen::Quaterniond LookRotation(const Eigen::Vector3d& forward, const Eigen::Vector3d& down);

// `bearing` (unit) tilted by a random angle about a random axis orthogonal to
// it: each tangent component of the angular error is normal with standard
// deviation `sigma_rad`. Deterministic for a given generator state.
Eigen::Vector3d PerturbBearing(const Eigen::Vector3d& bearing, double sigma_rad,
                               std::mt19937_64* rng);

// A uniformly distributed random unit vector.
Eigen::Vector3d RandomUnitVector(std::mt19937_64* rng);

// A random rigid transform: rotation by `angle_rad` about a random axis and a
// translation of length `translation_m` in a random direction.
Rigid3d RandomRigid(double angle_rad, double translation_m, std::mt19937_64* rng);

// Uniformly distributed points in the spherical shell between `min_radius_m`
// and `max_radius_m` around `centre`.
std::vector<Eigen::Vector3d> RandomPointsInShell(const Eigen::Vector3d& centre, double min_radius_m,
                                                 double max_radius_m, int count,
                                                 std::mt19937_64* rng);

// A noise-free view of a point by one camera of a rig.
struct CameraView {
  int camera = 0;
  Eigen::Vector3d bearing_in_cam = Eigen::Vector3d::UnitZ();  // unit
};

// The cameras of the rig at `world_from_body` that see `point_in_world`
// within `max_incidence_deg` of their optical axes (above 90 for fisheyes),
// with the exact bearings.
std::vector<CameraView> ViewsOfPoint(const std::vector<Rigid3d>& body_from_cam,
                                     const Rigid3d& world_from_body,
                                     const Eigen::Vector3d& point_in_world,
                                     double max_incidence_deg);

}  // namespace mcoo
