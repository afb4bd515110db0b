#pragma once

// Internal to src/slam/geometry: the Ceres cost functions shared by its
// estimators. It includes Ceres headers, which compile slowly, so only the
// geometry .cc files include it; public headers stay Ceres-free.

#include <memory>
#include <optional>
#include <vector>

#include <ceres/cost_function.h>
#include <ceres/loss_function.h>
#include <ceres/sized_cost_function.h>
#include <Eigen/Core>

#include "graph/geometry/rigid3.h"
#include "slam/geometry/bearing_residual.h"
#include "slam/geometry/robust_loss.h"

namespace mcoo::geometry_internal {

// Residual and ambient Jacobians of the bearing residual of `point_in_world`
// seen by a camera (cam_from_body fixed) on a body at world_from_body =
// (quaternion [x y z w], translation). Jacobian pointers may be null; they
// are 2x4, 2x3 and 2x3 row-major. Returns false when the point sits at the
// camera centre. The quaternion enters through the unit-quaternion rotation
// formula evaluated on the raw coefficients, so the Jacobians are those of
// exactly the function computed here.
bool EvaluateBearing(const Eigen::Matrix<double, 2, 3>& tangent_basis_t,
                     const Eigen::Matrix3d& cam_from_body_rotation,
                     const Eigen::Vector3d& cam_from_body_translation, const double* rotation,
                     const double* translation, const double* point_in_world, double* residual,
                     double* jacobian_rotation, double* jacobian_translation,
                     double* jacobian_point);

// Pose refinement: parameters world_from_body rotation (4) and translation
// (3); the world point and the extrinsics are fixed.
class RigPoseBearingCost final : public ceres::SizedCostFunction<2, 4, 3> {
 public:
  RigPoseBearingCost(const Eigen::Vector3d& bearing_in_cam, const Rigid3d& body_from_cam,
                     const Eigen::Vector3d& point_in_world);
  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override;

 private:
  Eigen::Matrix<double, 2, 3> tangent_basis_t_;
  Eigen::Matrix3d cam_from_body_rotation_;
  Eigen::Vector3d cam_from_body_translation_;
  Eigen::Vector3d point_in_world_;
};

// Bundle adjustment: parameters world_from_body rotation (4), translation (3)
// and the world point (3); the extrinsics are fixed.
class BundleBearingCost final : public ceres::SizedCostFunction<2, 4, 3, 3> {
 public:
  BundleBearingCost(const Eigen::Vector3d& bearing_in_cam, const Rigid3d& body_from_cam);
  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override;

 private:
  Eigen::Matrix<double, 2, 3> tangent_basis_t_;
  Eigen::Matrix3d cam_from_body_rotation_;
  Eigen::Vector3d cam_from_body_translation_;
};

// A relative-pose edge of the pose graph: parameters world_from_a rotation
// (4), translation (3), world_from_b rotation (4), translation (3). The 6D
// residual is sqrt_information * [2 vec(dq); dt] of the error transform
// measured_a_from_b^-1 * (world_from_a^-1 * world_from_b): rotation first
// (radians, for small errors), then translation (metres, in frame b).
std::unique_ptr<ceres::CostFunction> CreatePoseGraphCost(
    const Rigid3d& measured_a_from_b, const Eigen::Matrix<double, 6, 6>& sqrt_information);

// The Ceres loss for `loss` with its scale given as an angle in radians (the
// residual norm at which it starts to down-weight); null for kNone.
std::unique_ptr<ceres::LossFunction> CreateLoss(RobustLoss loss, double scale_rad);

// Upper triangular square root of a symmetric positive definite 6x6 matrix:
// sqrt^T * sqrt = information. False when it is not positive definite.
bool SqrtInformation(const Eigen::Matrix<double, 6, 6>& information,
                     Eigen::Matrix<double, 6, 6>* sqrt_information);

// The Ceres parameter blocks of a set of poses: per pose a rotation block
// (quaternion coefficients x y z w) and a translation block, all in one
// array in pose order. Ceres orders the parameter blocks of an elimination
// group (and of a sparse Cholesky problem) by address, so blocks in separate
// allocations would make that order, and so the last bits of the solution,
// depend on where the heap put them: runs of one input would differ.
class PoseBlocks {
 public:
  explicit PoseBlocks(const std::vector<Rigid3d>& poses) : values_(kSize * poses.size()) {
    for (size_t index = 0; index < poses.size(); ++index) {
      Eigen::Map<Eigen::Vector4d>(rotation(index)) = poses[index].rotation.normalized().coeffs();
      Eigen::Map<Eigen::Vector3d>(translation(index)) = poses[index].translation;
    }
  }
  double* rotation(size_t index) { return values_.data() + kSize * index; }
  double* translation(size_t index) { return values_.data() + kSize * index + 4; }
  Rigid3d pose(size_t index) const {
    const double* values = values_.data() + kSize * index;
    return Rigid3d(Eigen::Quaterniond(Eigen::Map<const Eigen::Vector4d>(values)),
                   Eigen::Map<const Eigen::Vector3d>(values + 4));
  }

 private:
  static constexpr size_t kSize = 7;
  std::vector<double> values_;
};

// Evaluates `cost` with all Jacobians at the parameter blocks `blocks`;
// nullopt when the cost reports failure.
std::optional<CostEvaluation> EvaluateCostFunction(const ceres::CostFunction& cost,
                                                   const std::vector<const double*>& blocks);

}  // namespace mcoo::geometry_internal
