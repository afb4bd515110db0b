#include "slam/camera/pinhole_camera.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <limits>
#include <utility>

#include <Eigen/LU>

namespace mcoo {
namespace {

constexpr double kInfinity = std::numeric_limits<double>::infinity();

// The radius up to which the distortion F(m) = R(|m|) m + T(m) is provably
// injective, R(r) = 1 + k1 r^2 + k2 r^4 and T the tangential part. The
// symmetric part of dF/dm has eigenvalues R'(r) = d/dr [r R(r)] (radially)
// and R(r) (tangentially), perturbed by dT/dm, whose norm is at most
// c r with c = 4 sqrt(3) |(p1, p2)|. Where min(R', R) > c r on a disc the
// symmetric part is positive definite, so F is injective there. Without
// tangential terms this is exactly where the radial part stops increasing.
double InjectiveRadius(double k1, double k2, double p1, double p2) {
  const double c = 4.0 * std::sqrt(3.0) * std::hypot(p1, p2);
  const auto margin = [&](double r) {
    const double r2 = r * r;
    const double radial = 1.0 + r2 * (k1 + k2 * r2);
    const double radial_derivative = 1.0 + r2 * (3.0 * k1 + 5.0 * k2 * r2);
    return std::min(radial, radial_derivative) - c * r;
  };
  // Scan geometrically growing radii for the first sign change, then bisect.
  constexpr double kFirst = 1e-4;
  constexpr double kLast = 1e7;
  constexpr double kRatio = 1.002;
  double previous = 0.0;
  for (double r = kFirst; r <= kLast; r *= kRatio) {
    if (margin(r) <= 0.0) {
      double lo = previous;
      double hi = r;
      for (int iteration = 0; iteration < 200; ++iteration) {
        const double mid = 0.5 * (lo + hi);
        if (mid <= lo || mid >= hi) break;
        (margin(mid) > 0.0 ? lo : hi) = mid;
      }
      return lo;
    }
    previous = r;
  }
  return kInfinity;
}

}  // namespace

RadtanDistortion::RadtanDistortion(const std::vector<double>& coeffs) {
  assert(coeffs.empty() || coeffs.size() == 4);
  if (coeffs.size() == 4) {
    k1_ = coeffs[0];
    k2_ = coeffs[1];
    p1_ = coeffs[2];
    p2_ = coeffs[3];
  }
  max_radius_ = InjectiveRadius(k1_, k2_, p1_, p2_);
  max_radius_squared_ = max_radius_ * max_radius_;
}

Eigen::Vector2d RadtanDistortion::Distort(const Eigen::Vector2d& undistorted,
                                          Eigen::Matrix2d* jacobian) const {
  const double x = undistorted.x();
  const double y = undistorted.y();
  const double xx = x * x;
  const double yy = y * y;
  const double xy = x * y;
  const double r2 = xx + yy;
  const double radial = 1.0 + r2 * (k1_ + k2_ * r2);
  const Eigen::Vector2d distorted(x * radial + 2.0 * p1_ * xy + p2_ * (r2 + 2.0 * xx),
                                  y * radial + p1_ * (r2 + 2.0 * yy) + 2.0 * p2_ * xy);
  if (jacobian != nullptr) {
    // d(radial)/d(x) = 2 x (k1 + 2 k2 r^2), likewise for y.
    const double dradial = 2.0 * (k1_ + 2.0 * k2_ * r2);
    (*jacobian)(0, 0) = radial + xx * dradial + 2.0 * p1_ * y + 6.0 * p2_ * x;
    (*jacobian)(0, 1) = xy * dradial + 2.0 * p1_ * x + 2.0 * p2_ * y;
    (*jacobian)(1, 0) = xy * dradial + 2.0 * p1_ * x + 2.0 * p2_ * y;
    (*jacobian)(1, 1) = radial + yy * dradial + 6.0 * p1_ * y + 2.0 * p2_ * x;
  }
  return distorted;
}

std::optional<Eigen::Vector2d> RadtanDistortion::Undistort(const Eigen::Vector2d& distorted) const {
  if (!distorted.allFinite()) return std::nullopt;
  if (IsIdentity()) return distorted;
  constexpr int kMaxIterations = 50;
  constexpr int kMaxHalvings = 30;
  const double scale = 1.0 + distorted.norm();
  const double done_tolerance = 1e-15 * scale;
  const double accept_tolerance = 1e-12 * scale;

  Eigen::Vector2d point = distorted * RadialUndistortionScale(distorted.norm());
  Eigen::Matrix2d jacobian;
  Eigen::Vector2d residual = Distort(point, &jacobian) - distorted;
  double residual_norm = residual.norm();
  for (int iteration = 0; iteration < kMaxIterations && residual_norm > done_tolerance;
       ++iteration) {
    if (!(std::abs(jacobian.determinant()) > 1e-300)) return std::nullopt;
    Eigen::Vector2d step = jacobian.inverse() * residual;
    // Backtrack so that the residual never grows (guards against overshoot
    // where the distortion bends strongly).
    bool improved = false;
    for (int halving = 0; halving < kMaxHalvings && !improved; ++halving, step *= 0.5) {
      const Eigen::Vector2d candidate = point - step;
      Eigen::Matrix2d candidate_jacobian;
      const Eigen::Vector2d candidate_residual =
          Distort(candidate, &candidate_jacobian) - distorted;
      if (candidate_residual.norm() < residual_norm) {
        point = candidate;
        jacobian = candidate_jacobian;
        residual = candidate_residual;
        residual_norm = candidate_residual.norm();
        improved = true;
      }
    }
    if (!improved) break;
  }
  if (!(residual_norm <= accept_tolerance) || !InDomain(point)) return std::nullopt;
  return point;
}

double RadtanDistortion::RadialUndistortionScale(double distorted_radius) const {
  if (!(distorted_radius > 0.0)) return 1.0;
  // Solve r (1 + k1 r^2 + k2 r^4) = distorted_radius on [0, max_radius_),
  // where the left side increases: Newton kept inside a shrinking bracket.
  const auto radial = [&](double r) { return r * (1.0 + r * r * (k1_ + k2_ * r * r)); };
  double lo = 0.0;
  double hi = max_radius_;
  if (!std::isfinite(hi)) {
    hi = std::max(1.0, distorted_radius);
    while (radial(hi) < distorted_radius && hi < 1e150) hi *= 2.0;
  }
  if (!(radial(hi) > distorted_radius)) return hi / distorted_radius;
  double r = std::min(distorted_radius, 0.5 * hi);
  for (int iteration = 0; iteration < 200; ++iteration) {
    const double residual = radial(r) - distorted_radius;
    if (residual == 0.0) break;
    (residual > 0.0 ? hi : lo) = r;
    const double r2 = r * r;
    double next = r - residual / (1.0 + r2 * (3.0 * k1_ + 5.0 * k2_ * r2));
    if (!(next > lo && next < hi)) next = 0.5 * (lo + hi);
    if (std::abs(next - r) <= 1e-16 * r) break;
    r = next;
  }
  return r / distorted_radius;
}

PinholeCamera::PinholeCamera(DistortionType distortion, int width, int height,
                             std::vector<double> intrinsics, std::vector<double> distortion_coeffs)
    : CameraModel(ProjectionType::kPinhole, distortion, width, height, std::move(intrinsics),
                  std::move(distortion_coeffs)) {
  assert(distortion == DistortionType::kNone || distortion == DistortionType::kRadtan);
  assert(this->intrinsics().size() == 4);
  fx_ = this->intrinsics()[0];
  fy_ = this->intrinsics()[1];
  cx_ = this->intrinsics()[2];
  cy_ = this->intrinsics()[3];
  radtan_ = RadtanDistortion(this->distortion_coeffs());
  max_normalized_radius_ =
      std::min(std::tan(kPinholeMaxIncidenceAngle), radtan_.MaxUndistortedRadius());
  max_incidence_ = std::atan(max_normalized_radius_);
}

std::optional<Eigen::Vector2d> PinholeCamera::Project(const Eigen::Vector3d& point_in_cam) const {
  return ProjectWithJacobian(point_in_cam, nullptr);
}

std::optional<Eigen::Vector2d> PinholeCamera::ProjectWithJacobian(
    const Eigen::Vector3d& point_in_cam, Eigen::Matrix<double, 2, 3>* jacobian) const {
  const double z = point_in_cam.z();
  if (!point_in_cam.allFinite() || !(z > 0.0)) return std::nullopt;
  // Compare without dividing so that tiny z cannot overflow.
  if (!(point_in_cam.head<2>().norm() < max_normalized_radius_ * z)) return std::nullopt;
  const double inv_z = 1.0 / z;
  const Eigen::Vector2d normalized = point_in_cam.head<2>() * inv_z;
  Eigen::Matrix2d distortion_jacobian;
  const Eigen::Vector2d distorted =
      radtan_.Distort(normalized, jacobian != nullptr ? &distortion_jacobian : nullptr);
  if (jacobian != nullptr) {
    Eigen::Matrix<double, 2, 3> normalized_jacobian;
    normalized_jacobian << inv_z, 0.0, -normalized.x() * inv_z,  //
        0.0, inv_z, -normalized.y() * inv_z;
    const Eigen::Matrix<double, 2, 3> chain = distortion_jacobian * normalized_jacobian;
    jacobian->row(0) = fx_ * chain.row(0);
    jacobian->row(1) = fy_ * chain.row(1);
  }
  return Eigen::Vector2d(fx_ * distorted.x() + cx_, fy_ * distorted.y() + cy_);
}

std::optional<Eigen::Vector3d> PinholeCamera::Unproject(const Eigen::Vector2d& pixel) const {
  const Eigen::Vector2d distorted((pixel.x() - cx_) / fx_, (pixel.y() - cy_) / fy_);
  const std::optional<Eigen::Vector2d> normalized = radtan_.Undistort(distorted);
  if (!normalized || !(normalized->norm() < max_normalized_radius_)) return std::nullopt;
  return Eigen::Vector3d(normalized->x(), normalized->y(), 1.0).normalized();
}

std::unique_ptr<CameraModel> PinholeCamera::Clone() const {
  return std::make_unique<PinholeCamera>(*this);
}

}  // namespace mcoo
