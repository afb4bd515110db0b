#pragma once

#include <memory>
#include <optional>
#include <vector>

#include <Eigen/Core>

#include "slam/camera/camera_model.h"

namespace mcoo {

// Extended unified camera model (Khomutenko, Garcia, Martinet 2016; Kalibr
// "eucm"): the unified model on an ellipsoid,
//   rho = sqrt(beta (x^2 + y^2) + z^2),
//   pixel = f * (x, y) / (alpha rho + (1 - alpha) z) + c.
// Valid where z > -w rho with w = min(alpha, 1 - alpha) / max(alpha, 1 - alpha),
// exactly the region where it is defined and injective; Unproject needs
// r^2 < 1 / ((2 alpha - 1) beta) when alpha > 0.5. Build it with CreateCameraModel.
class EucmCamera final : public CameraModel {
 public:
  // intrinsics [alpha beta fx fy cx cy], alpha in [0, 1], beta > 0.
  EucmCamera(int width, int height, std::vector<double> intrinsics);

  std::optional<Eigen::Vector2d> Project(const Eigen::Vector3d& point_in_cam) const override;
  std::optional<Eigen::Vector2d> ProjectWithJacobian(
      const Eigen::Vector3d& point_in_cam, Eigen::Matrix<double, 2, 3>* jacobian) const override;
  std::optional<Eigen::Vector3d> Unproject(const Eigen::Vector2d& pixel) const override;
  double MaxIncidenceAngle() const override { return max_incidence_; }
  std::unique_ptr<CameraModel> Clone() const override;

 private:
  double alpha_, beta_, fx_, fy_, cx_, cy_;
  double w_;  // valid where z > -w rho
  double max_incidence_;
};

}  // namespace mcoo
