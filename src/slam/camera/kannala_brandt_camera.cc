#include "slam/camera/kannala_brandt_camera.h"

#include <cassert>
#include <cmath>
#include <utility>

namespace mcoo {
namespace {

constexpr double kPi = 3.14159265358979323846;

}  // namespace

KannalaBrandtCamera::KannalaBrandtCamera(int width, int height, std::vector<double> intrinsics,
                                         std::vector<double> distortion_coeffs)
    : CameraModel(ProjectionType::kPinhole, DistortionType::kEquidistant, width, height,
                  std::move(intrinsics), std::move(distortion_coeffs)) {
  assert(this->intrinsics().size() == 4 && this->distortion_coeffs().size() == 4);
  fx_ = this->intrinsics()[0];
  fy_ = this->intrinsics()[1];
  cx_ = this->intrinsics()[2];
  cy_ = this->intrinsics()[3];
  k1_ = this->distortion_coeffs()[0];
  k2_ = this->distortion_coeffs()[1];
  k3_ = this->distortion_coeffs()[2];
  k4_ = this->distortion_coeffs()[3];

  // The first angle in (0, pi] where d(theta_d)/d(theta) reaches zero: scan,
  // then bisect the first sign change. The derivative is 1 at theta = 0.
  max_theta_ = kPi;
  constexpr int kSamples = 4096;
  double previous = 0.0;
  for (int i = 1; i <= kSamples; ++i) {
    const double theta = kPi * i / kSamples;
    if (DistortedAngleDerivative(theta) <= 0.0) {
      double lo = previous;
      double hi = theta;
      for (int iteration = 0; iteration < 100 && hi - lo > 0.0; ++iteration) {
        const double mid = 0.5 * (lo + hi);
        if (mid <= lo || mid >= hi) break;
        (DistortedAngleDerivative(mid) > 0.0 ? lo : hi) = mid;
      }
      max_theta_ = lo;
      break;
    }
    previous = theta;
  }
  max_distorted_angle_ = DistortedAngle(max_theta_);
}

double KannalaBrandtCamera::DistortedAngle(double theta) const {
  const double t2 = theta * theta;
  return theta * (1.0 + t2 * (k1_ + t2 * (k2_ + t2 * (k3_ + t2 * k4_))));
}

double KannalaBrandtCamera::DistortedAngleDerivative(double theta) const {
  const double t2 = theta * theta;
  return 1.0 + t2 * (3.0 * k1_ + t2 * (5.0 * k2_ + t2 * (7.0 * k3_ + t2 * 9.0 * k4_)));
}

std::optional<Eigen::Vector2d> KannalaBrandtCamera::Project(
    const Eigen::Vector3d& point_in_cam) const {
  return ProjectWithJacobian(point_in_cam, nullptr);
}

std::optional<Eigen::Vector2d> KannalaBrandtCamera::ProjectWithJacobian(
    const Eigen::Vector3d& point_in_cam, Eigen::Matrix<double, 2, 3>* jacobian) const {
  if (!point_in_cam.allFinite()) return std::nullopt;
  const double x = point_in_cam.x();
  const double y = point_in_cam.y();
  const double z = point_in_cam.z();
  const double rho = std::hypot(x, y);
  if (rho == 0.0 && !(z > 0.0)) return std::nullopt;  // the centre or straight behind
  const double theta = std::atan2(rho, z);
  if (!(theta < max_theta_)) return std::nullopt;

  // pixel = f * g * (x, y) + c with g = theta_d / rho. The Jacobian needs
  // h = (1/rho) dg/drho, a 0/0 form on the axis, so close to it (z > 0) both
  // come from the series theta_d / rho = (1 + (k1 - 1/3) (rho/z)^2) / z.
  double g;
  double h;
  if (rho < 1e-7 * z) {
    const double inv_z = 1.0 / z;
    const double q2 = (rho * inv_z) * (rho * inv_z);
    g = inv_z * (1.0 + (k1_ - 1.0 / 3.0) * q2);
    h = 2.0 * (k1_ - 1.0 / 3.0) * inv_z * inv_z * inv_z;
  } else {
    g = DistortedAngle(theta) / rho;
    h = 0.0;  // only needed with the Jacobian
  }
  if (jacobian != nullptr) {
    const double range_squared = rho * rho + z * z;
    const double dtheta_d = DistortedAngleDerivative(theta);
    if (!(rho < 1e-7 * z)) {
      // dtheta/drho = z / range^2, dtheta/dz = -rho / range^2.
      h = (dtheta_d * z / range_squared - g) / (rho * rho);
    }
    const double dg_dz = -dtheta_d / range_squared;  // dg/dz = theta_d' dtheta/dz / rho
    (*jacobian) << fx_ * (g + x * x * h), fx_ * x * y * h, fx_ * x * dg_dz,  //
        fy_ * x * y * h, fy_ * (g + y * y * h), fy_ * y * dg_dz;
  }
  return Eigen::Vector2d(fx_ * g * x + cx_, fy_ * g * y + cy_);
}

std::optional<Eigen::Vector3d> KannalaBrandtCamera::Unproject(const Eigen::Vector2d& pixel) const {
  const Eigen::Vector2d distorted((pixel.x() - cx_) / fx_, (pixel.y() - cy_) / fy_);
  if (!distorted.allFinite()) return std::nullopt;
  const double target = distorted.norm();
  if (target == 0.0) return Eigen::Vector3d(0.0, 0.0, 1.0);
  if (!(target < max_distorted_angle_)) return std::nullopt;

  // Newton on theta_d(theta) = target, kept inside a shrinking bracket
  // (theta_d increases on [0, max_theta_)); bisects when a step leaves it.
  const double done_tolerance = 1e-15 * (1.0 + target);
  double lo = 0.0;
  double hi = max_theta_;
  double theta = target < hi ? target : 0.5 * hi;
  double residual = DistortedAngle(theta) - target;
  for (int iteration = 0; iteration < 100 && std::abs(residual) > done_tolerance; ++iteration) {
    (residual > 0.0 ? hi : lo) = theta;
    double next = theta - residual / DistortedAngleDerivative(theta);
    if (!(next > lo && next < hi)) next = 0.5 * (lo + hi);
    if (next == theta) break;
    theta = next;
    residual = DistortedAngle(theta) - target;
  }
  if (!(std::abs(residual) <= 1e-12 * (1.0 + target)) || !(theta < max_theta_)) {
    return std::nullopt;
  }
  const double scale = std::sin(theta) / target;
  return Eigen::Vector3d(scale * distorted.x(), scale * distorted.y(), std::cos(theta));
}

std::unique_ptr<CameraModel> KannalaBrandtCamera::Clone() const {
  return std::make_unique<KannalaBrandtCamera>(*this);
}

}  // namespace mcoo
