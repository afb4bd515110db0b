#include "slam/camera/unified_camera.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <utility>

namespace mcoo {

UnifiedCamera::UnifiedCamera(DistortionType distortion, int width, int height,
                             std::vector<double> intrinsics, std::vector<double> distortion_coeffs)
    : CameraModel(ProjectionType::kUnified, distortion, width, height, std::move(intrinsics),
                  std::move(distortion_coeffs)) {
  assert(distortion == DistortionType::kNone || distortion == DistortionType::kRadtan);
  assert(this->intrinsics().size() == 5);
  xi_ = this->intrinsics()[0];
  fx_ = this->intrinsics()[1];
  fy_ = this->intrinsics()[2];
  cx_ = this->intrinsics()[3];
  cy_ = this->intrinsics()[4];
  radtan_ = RadtanDistortion(this->distortion_coeffs());
  min_cos_incidence_ = -std::min(xi_, xi_ > 0.0 ? 1.0 / xi_ : 0.0);
  max_incidence_ = std::acos(min_cos_incidence_);
  // The radtan limit, where it lies inside the sphere model's image, lowers it.
  const double r = radtan_.MaxUndistortedRadius();
  const double discriminant = 1.0 + (1.0 - xi_ * xi_) * r * r;
  if (std::isfinite(r) && discriminant > 0.0) {
    const double lambda = (xi_ + std::sqrt(discriminant)) / (1.0 + r * r);
    max_incidence_ = std::min(max_incidence_, std::atan2(lambda * r, lambda - xi_));
  }
}

std::optional<Eigen::Vector2d> UnifiedCamera::Project(const Eigen::Vector3d& point_in_cam) const {
  return ProjectWithJacobian(point_in_cam, nullptr);
}

std::optional<Eigen::Vector2d> UnifiedCamera::ProjectWithJacobian(
    const Eigen::Vector3d& point_in_cam, Eigen::Matrix<double, 2, 3>* jacobian) const {
  if (!point_in_cam.allFinite()) return std::nullopt;
  const double range = point_in_cam.norm();
  if (!(range > 0.0) || !(point_in_cam.z() > min_cos_incidence_ * range)) return std::nullopt;
  // Positive in the valid domain: z + xi |p| > (xi - min(xi, 1/xi)) |p| >= 0.
  const double denominator = point_in_cam.z() + xi_ * range;
  if (!(denominator > 0.0)) return std::nullopt;
  const Eigen::Vector2d normalized = point_in_cam.head<2>() / denominator;
  if (!radtan_.InDomain(normalized)) return std::nullopt;
  Eigen::Matrix2d distortion_jacobian;
  const Eigen::Vector2d distorted =
      radtan_.Distort(normalized, jacobian != nullptr ? &distortion_jacobian : nullptr);
  if (jacobian != nullptr) {
    // m = (x, y) / D with D = z + xi |p|:  dm/dp = (I_2x3 - m dD/dp) / D.
    const Eigen::RowVector3d ddenominator =
        Eigen::RowVector3d(0.0, 0.0, 1.0) + (xi_ / range) * point_in_cam.transpose();
    Eigen::Matrix<double, 2, 3> normalized_jacobian = -normalized * ddenominator;
    normalized_jacobian(0, 0) += 1.0;
    normalized_jacobian(1, 1) += 1.0;
    normalized_jacobian /= denominator;
    const Eigen::Matrix<double, 2, 3> chain = distortion_jacobian * normalized_jacobian;
    jacobian->row(0) = fx_ * chain.row(0);
    jacobian->row(1) = fy_ * chain.row(1);
  }
  return Eigen::Vector2d(fx_ * distorted.x() + cx_, fy_ * distorted.y() + cy_);
}

std::optional<Eigen::Vector3d> UnifiedCamera::Lift(const Eigen::Vector2d& normalized) const {
  // Intersects the ray through (m, 1) from (0, 0, -xi) with the unit sphere;
  // for xi > 1 the rays with r^2 >= 1 / (xi^2 - 1) miss or graze it.
  const double r2 = normalized.squaredNorm();
  const double discriminant = 1.0 + (1.0 - xi_ * xi_) * r2;
  if (!(discriminant > 0.0)) return std::nullopt;
  const double lambda = (xi_ + std::sqrt(discriminant)) / (1.0 + r2);
  const Eigen::Vector3d point(lambda * normalized.x(), lambda * normalized.y(), lambda - xi_);
  const double range = point.norm();
  if (!(range > 0.0) || !(point.z() > min_cos_incidence_ * range)) return std::nullopt;
  return point / range;
}

std::optional<Eigen::Vector3d> UnifiedCamera::Unproject(const Eigen::Vector2d& pixel) const {
  const Eigen::Vector2d distorted((pixel.x() - cx_) / fx_, (pixel.y() - cy_) / fy_);
  const std::optional<Eigen::Vector2d> normalized = radtan_.Undistort(distorted);
  if (!normalized) return std::nullopt;
  return Lift(*normalized);
}

std::unique_ptr<CameraModel> UnifiedCamera::Clone() const {
  return std::make_unique<UnifiedCamera>(*this);
}

}  // namespace mcoo
