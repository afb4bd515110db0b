#pragma once

#include <limits>
#include <memory>
#include <optional>
#include <vector>

#include <Eigen/Core>

#include "slam/camera/camera_model.h"

namespace mcoo {

// The largest incidence angle a pinhole camera accepts (89 degrees): beyond
// it x/z grows without bound and pixels carry no usable direction.
inline constexpr double kPinholeMaxIncidenceAngle = 89.0 * 3.14159265358979323846 / 180.0;

// Radial-tangential (plumb bob without k3) distortion of normalized image
// coordinates, shared by the pinhole and unified models. Coefficients are
// [k1 k2 p1 p2]; an empty list means no distortion.
class RadtanDistortion {
 public:
  RadtanDistortion() = default;
  explicit RadtanDistortion(const std::vector<double>& coeffs);

  // Distorts an undistorted normalized point; writes d(distorted)/d(point).
  Eigen::Vector2d Distort(const Eigen::Vector2d& undistorted,
                          Eigen::Matrix2d* jacobian = nullptr) const;

  // Inverts Distort by Newton's method, started from the inverse of the
  // radial part alone. Returns nullopt when it does not converge or the
  // solution lies outside the injective region (radius >= MaxUndistortedRadius()).
  std::optional<Eigen::Vector2d> Undistort(const Eigen::Vector2d& distorted) const;

  // The undistorted radius up to which the distortion is injective: where
  // the radial part r (1 + k1 r^2 + k2 r^4) stops increasing, brought in
  // slightly by a bound on the tangential terms (exact when p1 = p2 = 0);
  // infinity when there is no limit. Points at or beyond it are rejected.
  double MaxUndistortedRadius() const { return max_radius_; }

  // True when the undistorted point lies strictly inside MaxUndistortedRadius().
  bool InDomain(const Eigen::Vector2d& undistorted) const {
    return undistorted.squaredNorm() < max_radius_squared_;
  }

  bool IsIdentity() const { return k1_ == 0.0 && k2_ == 0.0 && p1_ == 0.0 && p2_ == 0.0; }

 private:
  // Undistorted / distorted radius for the radial part alone.
  double RadialUndistortionScale(double distorted_radius) const;

  double k1_ = 0.0;
  double k2_ = 0.0;
  double p1_ = 0.0;
  double p2_ = 0.0;
  double max_radius_ = std::numeric_limits<double>::infinity();
  double max_radius_squared_ = std::numeric_limits<double>::infinity();
};

// Pinhole projection x = f * X/Z + c with no or radtan distortion. Valid for
// points in front of the camera (z > 0) up to kPinholeMaxIncidenceAngle and
// inside the radius where the radtan distortion is injective. Build it with
// CreateCameraModel, which validates the parameters.
class PinholeCamera final : public CameraModel {
 public:
  // intrinsics [fx fy cx cy]; distortion_coeffs [] or [k1 k2 p1 p2].
  PinholeCamera(DistortionType distortion, int width, int height, std::vector<double> intrinsics,
                std::vector<double> distortion_coeffs);

  std::optional<Eigen::Vector2d> Project(const Eigen::Vector3d& point_in_cam) const override;
  std::optional<Eigen::Vector2d> ProjectWithJacobian(
      const Eigen::Vector3d& point_in_cam, Eigen::Matrix<double, 2, 3>* jacobian) const override;
  std::optional<Eigen::Vector3d> Unproject(const Eigen::Vector2d& pixel) const override;
  double MaxIncidenceAngle() const override { return max_incidence_; }
  std::unique_ptr<CameraModel> Clone() const override;

 private:
  double fx_, fy_, cx_, cy_;
  RadtanDistortion radtan_;
  // Largest accepted |(x/z, y/z)|: tan of the pinhole limit or the radtan limit.
  double max_normalized_radius_;
  double max_incidence_;
};

}  // namespace mcoo
