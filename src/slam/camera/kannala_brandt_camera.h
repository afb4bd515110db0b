#pragma once

#include <memory>
#include <optional>
#include <vector>

#include <Eigen/Core>

#include "slam/camera/camera_model.h"

namespace mcoo {

// Kannala-Brandt equidistant fisheye (Kalibr pinhole + equidistant, OpenCV
// cv::fisheye): theta_d = theta (1 + k1 theta^2 + k2 theta^4 + k3 theta^6 +
// k4 theta^8), pixel = f * theta_d * (x, y) / |(x, y)| + c, with theta the
// angle from the optical axis. Unlike cv::fisheye it is defined beyond 90
// degrees (z < 0), up to the first angle where theta_d stops increasing (at
// most pi), so that it stays injective. Build it with CreateCameraModel.
class KannalaBrandtCamera final : public CameraModel {
 public:
  // intrinsics [fx fy cx cy]; distortion_coeffs [k1 k2 k3 k4].
  KannalaBrandtCamera(int width, int height, std::vector<double> intrinsics,
                      std::vector<double> distortion_coeffs);

  std::optional<Eigen::Vector2d> Project(const Eigen::Vector3d& point_in_cam) const override;
  std::optional<Eigen::Vector2d> ProjectWithJacobian(
      const Eigen::Vector3d& point_in_cam, Eigen::Matrix<double, 2, 3>* jacobian) const override;
  std::optional<Eigen::Vector3d> Unproject(const Eigen::Vector2d& pixel) const override;
  double MaxIncidenceAngle() const override { return max_theta_; }
  std::unique_ptr<CameraModel> Clone() const override;

 private:
  // theta_d(theta) and its derivative.
  double DistortedAngle(double theta) const;
  double DistortedAngleDerivative(double theta) const;

  double fx_, fy_, cx_, cy_;
  double k1_, k2_, k3_, k4_;
  double max_theta_;            // theta_d increases strictly on [0, max_theta_)
  double max_distorted_angle_;  // theta_d(max_theta_)
};

}  // namespace mcoo
