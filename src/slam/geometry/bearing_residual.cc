#include "slam/geometry/bearing_residual.h"

#include <algorithm>
#include <cmath>

namespace mcoo {

namespace {
constexpr double kDegreesPerRadian = 180.0 / 3.14159265358979323846;
}  // namespace

Eigen::Matrix<double, 3, 2> TangentBasis(const Eigen::Vector3d& bearing) {
  const Eigen::Vector3d unit = bearing.normalized();
  // Cross with the coordinate axis least aligned with the bearing: the
  // product is never close to zero, so the basis is well conditioned for
  // every direction, the back hemisphere of a fisheye included.
  Eigen::Index axis = 0;
  unit.cwiseAbs().minCoeff(&axis);
  const Eigen::Vector3d first = unit.cross(Eigen::Vector3d::Unit(axis)).normalized();
  Eigen::Matrix<double, 3, 2> basis;
  basis.col(0) = first;
  basis.col(1) = unit.cross(first);
  return basis;
}

Eigen::Vector2d BearingResidual(const Eigen::Vector3d& bearing, const Eigen::Vector3d& direction) {
  return TangentBasis(bearing).transpose() * direction.normalized();
}

double CosAngle(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::clamp(a.dot(b) / (a.norm() * b.norm()), -1.0, 1.0);
}

double AngleDeg(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::atan2(a.cross(b).norm(), a.dot(b)) * kDegreesPerRadian;
}

}  // namespace mcoo
