#pragma once

#include <optional>
#include <vector>

#include <Eigen/Core>

#include "graph/geometry/rigid3.h"

namespace mcoo {

// Geometry on unit bearings: every estimator in slam/geometry compares an
// observed unit bearing (a keypoint unprojected by any camera model, fisheye
// rays beyond 90 degrees off-axis included) with the direction towards a
// predicted point, so none of them depends on a lens model.

// A fixed orthonormal basis [e1 e2] of the plane orthogonal to `bearing`
// (which need not be unit length but must be non-zero). It depends only on
// the observation, so residuals built on it are smooth in the parameters.
Eigen::Matrix<double, 3, 2> TangentBasis(const Eigen::Vector3d& bearing);

// The tangent-plane residual of an observed unit bearing and a predicted
// direction (any non-zero vector, e.g. the point in the camera frame):
// TangentBasis(bearing)^T * direction / |direction|. Its norm is sin(angle),
// so for small errors it is the angular error in radians, for any bearing
// direction. It vanishes also for the antipodal direction, which callers
// rule out with a positive-depth check (CosAngle > 0).
Eigen::Vector2d BearingResidual(const Eigen::Vector3d& bearing, const Eigen::Vector3d& direction);

// Cosine of the angle between two non-zero vectors, clamped to [-1, 1].
double CosAngle(const Eigen::Vector3d& a, const Eigen::Vector3d& b);

// The exact angle between two non-zero vectors, in degrees, in [0, 180].
double AngleDeg(const Eigen::Vector3d& a, const Eigen::Vector3d& b);

// The residual and the Jacobians of one Ceres cost function of this module,
// evaluated at the given parameters, in Ceres' ambient parameterization: a
// rotation block is the 4 quaternion coefficients in Eigen's memory order
// (x y z w, not renormalized), a translation or point block its 3 coordinates.
// Exposed so that tests can check the analytic Jacobians numerically without
// including Ceres.
struct CostEvaluation {
  Eigen::VectorXd residual;
  std::vector<Eigen::MatrixXd> jacobians;  // one residual_size x block_size matrix per block
};

// Evaluates the cost used by pose refinement (RefineGeneralizedAbsolutePose):
// parameter blocks [world_from_body rotation (4), world_from_body translation
// (3)], with the point and body_from_cam fixed. Nullopt when the point sits
// at the camera centre.
std::optional<CostEvaluation> EvaluateRigPoseBearingCost(const Eigen::Vector3d& bearing_in_cam,
                                                         const Rigid3d& body_from_cam,
                                                         const Eigen::Vector3d& point_in_world,
                                                         const Rigid3d& world_from_body);

// Evaluates the cost used by bundle adjustment (BundleAdjust): parameter
// blocks [world_from_body rotation (4), world_from_body translation (3),
// point_in_world (3)], with body_from_cam fixed.
std::optional<CostEvaluation> EvaluateBundleBearingCost(const Eigen::Vector3d& bearing_in_cam,
                                                        const Rigid3d& body_from_cam,
                                                        const Rigid3d& world_from_body,
                                                        const Eigen::Vector3d& point_in_world);

}  // namespace mcoo
