#include "slam/camera/eucm_camera.h"

#include <cassert>
#include <cmath>
#include <utility>

namespace mcoo {

EucmCamera::EucmCamera(int width, int height, std::vector<double> intrinsics)
    : CameraModel(ProjectionType::kEucm, DistortionType::kNone, width, height,
                  std::move(intrinsics), {}) {
  assert(this->intrinsics().size() == 6);
  alpha_ = this->intrinsics()[0];
  beta_ = this->intrinsics()[1];
  fx_ = this->intrinsics()[2];
  fy_ = this->intrinsics()[3];
  cx_ = this->intrinsics()[4];
  cy_ = this->intrinsics()[5];
  w_ = alpha_ > 0.5 ? (1.0 - alpha_) / alpha_ : alpha_ / (1.0 - alpha_);
  // The limit z = -w rho is a cone; in terms of the true angle t it reads
  // cos t = -w, sin t = sqrt(1 - w^2) / sqrt(beta) up to scale.
  max_incidence_ = std::atan2(std::sqrt(1.0 - w_ * w_) / std::sqrt(beta_), -w_);
}

std::optional<Eigen::Vector2d> EucmCamera::Project(const Eigen::Vector3d& point_in_cam) const {
  return ProjectWithJacobian(point_in_cam, nullptr);
}

std::optional<Eigen::Vector2d> EucmCamera::ProjectWithJacobian(
    const Eigen::Vector3d& point_in_cam, Eigen::Matrix<double, 2, 3>* jacobian) const {
  if (!point_in_cam.allFinite()) return std::nullopt;
  const double x = point_in_cam.x();
  const double y = point_in_cam.y();
  const double z = point_in_cam.z();
  const double rho = std::sqrt(beta_ * (x * x + y * y) + z * z);
  if (!(rho > 0.0) || !(z > -w_ * rho)) return std::nullopt;
  const double denominator = alpha_ * rho + (1.0 - alpha_) * z;
  if (!(denominator > 0.0)) return std::nullopt;
  const double inv_denominator = 1.0 / denominator;
  const double mx = x * inv_denominator;
  const double my = y * inv_denominator;
  if (jacobian != nullptr) {
    const Eigen::RowVector3d drho = Eigen::RowVector3d(beta_ * x, beta_ * y, z) / rho;
    const Eigen::RowVector3d ddenominator =
        alpha_ * drho + Eigen::RowVector3d(0.0, 0.0, 1.0 - alpha_);
    jacobian->row(0) = -mx * ddenominator;
    jacobian->row(1) = -my * ddenominator;
    (*jacobian)(0, 0) += 1.0;
    (*jacobian)(1, 1) += 1.0;
    jacobian->row(0) *= fx_ * inv_denominator;
    jacobian->row(1) *= fy_ * inv_denominator;
  }
  return Eigen::Vector2d(fx_ * mx + cx_, fy_ * my + cy_);
}

std::optional<Eigen::Vector3d> EucmCamera::Unproject(const Eigen::Vector2d& pixel) const {
  const double mx = (pixel.x() - cx_) / fx_;
  const double my = (pixel.y() - cy_) / fy_;
  if (!std::isfinite(mx) || !std::isfinite(my)) return std::nullopt;
  const double r2 = mx * mx + my * my;
  const double shrink = (2.0 * alpha_ - 1.0) * beta_;
  if (alpha_ > 0.5 && !(r2 < 1.0 / shrink)) return std::nullopt;
  const double mz =
      (1.0 - beta_ * alpha_ * alpha_ * r2) / (alpha_ * std::sqrt(1.0 - shrink * r2) + 1.0 - alpha_);
  const Eigen::Vector3d point(mx, my, mz);
  const double range = point.norm();
  const double rho = std::sqrt(beta_ * r2 + mz * mz);
  if (!(range > 0.0) || !(mz > -w_ * rho)) return std::nullopt;
  return point / range;
}

std::unique_ptr<CameraModel> EucmCamera::Clone() const {
  return std::make_unique<EucmCamera>(*this);
}

}  // namespace mcoo
