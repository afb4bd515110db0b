#include "slam/camera/double_sphere_camera.h"

#include <cassert>
#include <cmath>
#include <utility>

namespace mcoo {

DoubleSphereCamera::DoubleSphereCamera(int width, int height, std::vector<double> intrinsics)
    : CameraModel(ProjectionType::kDoubleSphere, DistortionType::kNone, width, height,
                  std::move(intrinsics), {}) {
  assert(this->intrinsics().size() == 6);
  xi_ = this->intrinsics()[0];
  alpha_ = this->intrinsics()[1];
  fx_ = this->intrinsics()[2];
  fy_ = this->intrinsics()[3];
  cx_ = this->intrinsics()[4];
  cy_ = this->intrinsics()[5];
  const double w1 = alpha_ <= 0.5 ? alpha_ / (1.0 - alpha_) : (1.0 - alpha_) / alpha_;
  w2_ = (w1 + xi_) / std::sqrt(2.0 * w1 * xi_ + xi_ * xi_ + 1.0);
  max_incidence_ = std::acos(-w2_);
}

std::optional<Eigen::Vector2d> DoubleSphereCamera::Project(
    const Eigen::Vector3d& point_in_cam) const {
  return ProjectWithJacobian(point_in_cam, nullptr);
}

std::optional<Eigen::Vector2d> DoubleSphereCamera::ProjectWithJacobian(
    const Eigen::Vector3d& point_in_cam, Eigen::Matrix<double, 2, 3>* jacobian) const {
  if (!point_in_cam.allFinite()) return std::nullopt;
  const double x = point_in_cam.x();
  const double y = point_in_cam.y();
  const double z = point_in_cam.z();
  const double d1 = point_in_cam.norm();
  if (!(d1 > 0.0) || !(z > -w2_ * d1)) return std::nullopt;
  const double k = xi_ * d1 + z;
  const double d2 = std::sqrt(x * x + y * y + k * k);
  const double denominator = alpha_ * d2 + (1.0 - alpha_) * k;
  if (!(denominator > 0.0)) return std::nullopt;
  const double inv_denominator = 1.0 / denominator;
  const double mx = x * inv_denominator;
  const double my = y * inv_denominator;
  if (jacobian != nullptr) {
    const Eigen::RowVector3d dd1 = point_in_cam.transpose() / d1;
    const Eigen::RowVector3d dk = xi_ * dd1 + Eigen::RowVector3d(0.0, 0.0, 1.0);
    const Eigen::RowVector3d dd2 = (Eigen::RowVector3d(x, y, 0.0) + k * dk) / d2;
    const Eigen::RowVector3d ddenominator = alpha_ * dd2 + (1.0 - alpha_) * dk;
    jacobian->row(0) = -mx * ddenominator;
    jacobian->row(1) = -my * ddenominator;
    (*jacobian)(0, 0) += 1.0;
    (*jacobian)(1, 1) += 1.0;
    jacobian->row(0) *= fx_ * inv_denominator;
    jacobian->row(1) *= fy_ * inv_denominator;
  }
  return Eigen::Vector2d(fx_ * mx + cx_, fy_ * my + cy_);
}

std::optional<Eigen::Vector3d> DoubleSphereCamera::Unproject(const Eigen::Vector2d& pixel) const {
  const double mx = (pixel.x() - cx_) / fx_;
  const double my = (pixel.y() - cy_) / fy_;
  if (!std::isfinite(mx) || !std::isfinite(my)) return std::nullopt;
  const double r2 = mx * mx + my * my;
  if (alpha_ > 0.5 && !(r2 < 1.0 / (2.0 * alpha_ - 1.0))) return std::nullopt;
  const double mz = (1.0 - alpha_ * alpha_ * r2) /
                    (alpha_ * std::sqrt(1.0 - (2.0 * alpha_ - 1.0) * r2) + 1.0 - alpha_);
  const double discriminant = mz * mz + (1.0 - xi_ * xi_) * r2;
  if (!(discriminant >= 0.0)) return std::nullopt;
  const double scale = (mz * xi_ + std::sqrt(discriminant)) / (mz * mz + r2);
  const Eigen::Vector3d point(scale * mx, scale * my, scale * mz - xi_);
  const double range = point.norm();
  if (!(range > 0.0) || !(point.z() > -w2_ * range)) return std::nullopt;
  return point / range;
}

std::unique_ptr<CameraModel> DoubleSphereCamera::Clone() const {
  return std::make_unique<DoubleSphereCamera>(*this);
}

}  // namespace mcoo
