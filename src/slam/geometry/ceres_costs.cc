#include "slam/geometry/ceres_costs.h"

#include <ceres/autodiff_cost_function.h>
#include <Eigen/Cholesky>
#include <Eigen/Geometry>

#include "slam/geometry/bearing_residual.h"

namespace mcoo {
namespace geometry_internal {

namespace {

// The autodiff functor behind CreatePoseGraphCost.
class PoseGraphResidual {
 public:
  PoseGraphResidual(const Rigid3d& measured_a_from_b,
                    const Eigen::Matrix<double, 6, 6>& sqrt_information)
      : measured_rotation_inverse_(measured_a_from_b.rotation.conjugate()),
        measured_translation_(measured_a_from_b.translation),
        sqrt_information_(sqrt_information) {}

  template <typename T>
  bool operator()(const T* rotation_a, const T* translation_a, const T* rotation_b,
                  const T* translation_b, T* residual) const {
    using Vector3 = Eigen::Matrix<T, 3, 1>;
    const Eigen::Map<const Eigen::Quaternion<T>> world_from_a_rotation(rotation_a);
    const Eigen::Map<const Vector3> world_from_a_translation(translation_a);
    const Eigen::Map<const Eigen::Quaternion<T>> world_from_b_rotation(rotation_b);
    const Eigen::Map<const Vector3> world_from_b_translation(translation_b);

    const Eigen::Quaternion<T> a_from_world_rotation = world_from_a_rotation.conjugate();
    const Eigen::Quaternion<T> a_from_b_rotation = a_from_world_rotation * world_from_b_rotation;
    const Vector3 a_from_b_translation =
        a_from_world_rotation * (world_from_b_translation - world_from_a_translation);

    const Eigen::Quaternion<T> measured_inverse = measured_rotation_inverse_.template cast<T>();
    const Eigen::Quaternion<T> error_rotation = measured_inverse * a_from_b_rotation;
    const Vector3 error_translation =
        measured_inverse * (a_from_b_translation - measured_translation_.template cast<T>());

    // q and -q are the same rotation: take the one with w >= 0 so that the
    // residual is small for small rotation errors.
    const T sign = error_rotation.w() < T(0.0) ? T(-2.0) : T(2.0);
    Eigen::Matrix<T, 6, 1> error;
    error.template head<3>() = sign * error_rotation.vec();
    error.template tail<3>() = error_translation;
    Eigen::Map<Eigen::Matrix<T, 6, 1>> residual_map(residual);
    residual_map = sqrt_information_.template cast<T>() * error;
    return true;
  }

 private:
  Eigen::Quaterniond measured_rotation_inverse_;
  Eigen::Vector3d measured_translation_;
  Eigen::Matrix<double, 6, 6> sqrt_information_;
};

}  // namespace

bool EvaluateBearing(const Eigen::Matrix<double, 2, 3>& tangent_basis_t,
                     const Eigen::Matrix3d& cam_from_body_rotation,
                     const Eigen::Vector3d& cam_from_body_translation, const double* rotation,
                     const double* translation, const double* point_in_world, double* residual,
                     double* jacobian_rotation, double* jacobian_translation,
                     double* jacobian_point) {
  // world_from_body rotation q = (w, u); body_from_world applies its
  // conjugate: M = (1 - 2|u|^2) I - 2 w [u]x + 2 u u^T.
  const Eigen::Vector3d u(rotation[0], rotation[1], rotation[2]);
  const double w = rotation[3];
  const Eigen::Vector3d delta = Eigen::Map<const Eigen::Vector3d>(point_in_world) -
                                Eigen::Map<const Eigen::Vector3d>(translation);
  const Eigen::Matrix3d body_from_world =
      (1.0 - 2.0 * u.squaredNorm()) * Eigen::Matrix3d::Identity() - 2.0 * w * Skew(u) +
      2.0 * u * u.transpose();
  const Eigen::Vector3d point_in_body = body_from_world * delta;
  const Eigen::Vector3d point_in_cam =
      cam_from_body_rotation * point_in_body + cam_from_body_translation;
  const double depth = point_in_cam.norm();
  if (!(depth > 1e-12)) return false;
  const Eigen::Vector3d direction = point_in_cam / depth;
  Eigen::Map<Eigen::Vector2d> residual_map(residual);
  residual_map = tangent_basis_t * direction;

  if (jacobian_rotation == nullptr && jacobian_translation == nullptr &&
      jacobian_point == nullptr) {
    return true;
  }
  using RowMajor23 = Eigen::Matrix<double, 2, 3, Eigen::RowMajor>;
  using RowMajor24 = Eigen::Matrix<double, 2, 4, Eigen::RowMajor>;
  // d(residual)/d(point_in_body): normalization, then the fixed extrinsics.
  const Eigen::Matrix<double, 2, 3> d_body =
      tangent_basis_t *
      ((Eigen::Matrix3d::Identity() - direction * direction.transpose()) / depth) *
      cam_from_body_rotation;
  const Eigen::Matrix<double, 2, 3> d_point = d_body * body_from_world;
  if (jacobian_point != nullptr) {
    Eigen::Map<RowMajor23> jacobian(jacobian_point);
    jacobian = d_point;
  }
  if (jacobian_translation != nullptr) {
    Eigen::Map<RowMajor23> jacobian(jacobian_translation);
    jacobian = -d_point;
  }
  if (jacobian_rotation != nullptr) {
    // point_in_body = (1 - 2|u|^2) d - 2 w (u x d) + 2 u (u . d).
    Eigen::Matrix<double, 3, 4> d_quaternion;
    d_quaternion.leftCols<3>() = -4.0 * delta * u.transpose() + 2.0 * w * Skew(delta) +
                                 2.0 * u.dot(delta) * Eigen::Matrix3d::Identity() +
                                 2.0 * u * delta.transpose();
    d_quaternion.col(3) = -2.0 * u.cross(delta);
    Eigen::Map<RowMajor24> jacobian(jacobian_rotation);
    jacobian = d_body * d_quaternion;
  }
  return true;
}

RigPoseBearingCost::RigPoseBearingCost(const Eigen::Vector3d& bearing_in_cam,
                                       const Rigid3d& body_from_cam,
                                       const Eigen::Vector3d& point_in_world)
    : tangent_basis_t_(TangentBasis(bearing_in_cam).transpose()),
      cam_from_body_rotation_(body_from_cam.rotation.toRotationMatrix().transpose()),
      cam_from_body_translation_(-cam_from_body_rotation_ * body_from_cam.translation),
      point_in_world_(point_in_world) {}

bool RigPoseBearingCost::Evaluate(double const* const* parameters, double* residuals,
                                  double** jacobians) const {
  return EvaluateBearing(tangent_basis_t_, cam_from_body_rotation_, cam_from_body_translation_,
                         parameters[0], parameters[1], point_in_world_.data(), residuals,
                         jacobians == nullptr ? nullptr : jacobians[0],
                         jacobians == nullptr ? nullptr : jacobians[1], nullptr);
}

BundleBearingCost::BundleBearingCost(const Eigen::Vector3d& bearing_in_cam,
                                     const Rigid3d& body_from_cam)
    : tangent_basis_t_(TangentBasis(bearing_in_cam).transpose()),
      cam_from_body_rotation_(body_from_cam.rotation.toRotationMatrix().transpose()),
      cam_from_body_translation_(-cam_from_body_rotation_ * body_from_cam.translation) {}

bool BundleBearingCost::Evaluate(double const* const* parameters, double* residuals,
                                 double** jacobians) const {
  return EvaluateBearing(
      tangent_basis_t_, cam_from_body_rotation_, cam_from_body_translation_, parameters[0],
      parameters[1], parameters[2], residuals, jacobians == nullptr ? nullptr : jacobians[0],
      jacobians == nullptr ? nullptr : jacobians[1], jacobians == nullptr ? nullptr : jacobians[2]);
}

std::unique_ptr<ceres::CostFunction> CreatePoseGraphCost(
    const Rigid3d& measured_a_from_b, const Eigen::Matrix<double, 6, 6>& sqrt_information) {
  return std::make_unique<ceres::AutoDiffCostFunction<PoseGraphResidual, 6, 4, 3, 4, 3>>(
      new PoseGraphResidual(measured_a_from_b, sqrt_information));
}

std::unique_ptr<ceres::LossFunction> CreateLoss(RobustLoss loss, double scale_rad) {
  switch (loss) {
    case RobustLoss::kNone:
      return nullptr;
    case RobustLoss::kHuber:
      return std::make_unique<ceres::HuberLoss>(scale_rad);
    case RobustLoss::kCauchy:
      return std::make_unique<ceres::CauchyLoss>(scale_rad);
  }
  return nullptr;
}

bool SqrtInformation(const Eigen::Matrix<double, 6, 6>& information,
                     Eigen::Matrix<double, 6, 6>* sqrt_information) {
  if (!information.allFinite()) return false;
  if (!information.isApprox(information.transpose(), 1e-9)) return false;
  const Eigen::LLT<Eigen::Matrix<double, 6, 6>> llt(information);
  if (llt.info() != Eigen::Success) return false;
  *sqrt_information = llt.matrixU();
  return true;
}

std::optional<CostEvaluation> EvaluateCostFunction(const ceres::CostFunction& cost,
                                                   const std::vector<const double*>& blocks) {
  CostEvaluation evaluation;
  evaluation.residual.resize(cost.num_residuals());
  std::vector<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> row_major;
  for (int32_t size : cost.parameter_block_sizes()) {
    row_major.emplace_back(cost.num_residuals(), size);
  }
  std::vector<double*> jacobians;
  for (auto& jacobian : row_major) jacobians.push_back(jacobian.data());
  if (!cost.Evaluate(blocks.data(), evaluation.residual.data(), jacobians.data())) {
    return std::nullopt;
  }
  for (const auto& jacobian : row_major) evaluation.jacobians.emplace_back(jacobian);
  return evaluation;
}

}  // namespace geometry_internal

std::optional<CostEvaluation> EvaluateRigPoseBearingCost(const Eigen::Vector3d& bearing_in_cam,
                                                         const Rigid3d& body_from_cam,
                                                         const Eigen::Vector3d& point_in_world,
                                                         const Rigid3d& world_from_body) {
  const geometry_internal::RigPoseBearingCost cost(bearing_in_cam, body_from_cam, point_in_world);
  return geometry_internal::EvaluateCostFunction(
      cost, {world_from_body.rotation.coeffs().data(), world_from_body.translation.data()});
}

std::optional<CostEvaluation> EvaluateBundleBearingCost(const Eigen::Vector3d& bearing_in_cam,
                                                        const Rigid3d& body_from_cam,
                                                        const Rigid3d& world_from_body,
                                                        const Eigen::Vector3d& point_in_world) {
  const geometry_internal::BundleBearingCost cost(bearing_in_cam, body_from_cam);
  return geometry_internal::EvaluateCostFunction(
      cost, {world_from_body.rotation.coeffs().data(), world_from_body.translation.data(),
             point_in_world.data()});
}

}  // namespace mcoo
