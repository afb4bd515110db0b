#pragma once

#include <memory>
#include <optional>
#include <vector>

#include <Eigen/Core>

#include "slam/camera/camera_model.h"

namespace mcoo {

// Double sphere model (Usenko, Demmel, Cremers 2018; Kalibr "ds"): the point
// is put on a unit sphere, shifted by xi, put on a second unit sphere and
// projected by a pinhole shifted by alpha / (1 - alpha):
//   d1 = |p|, d2 = |(x, y, xi d1 + z)|,
//   pixel = f * (x, y) / (alpha d2 + (1 - alpha) (xi d1 + z)) + c.
// Project uses the paper's domain z > -w2 d1; Unproject the paper's
// r^2 <= 1 / (2 alpha - 1) for alpha > 0.5 and then the same domain, so that
// the two stay inverse to each other. Build it with CreateCameraModel.
class DoubleSphereCamera final : public CameraModel {
 public:
  // intrinsics [xi alpha fx fy cx cy], xi in [-1, 1], alpha in [0, 1].
  DoubleSphereCamera(int width, int height, std::vector<double> intrinsics);

  std::optional<Eigen::Vector2d> Project(const Eigen::Vector3d& point_in_cam) const override;
  std::optional<Eigen::Vector2d> ProjectWithJacobian(
      const Eigen::Vector3d& point_in_cam, Eigen::Matrix<double, 2, 3>* jacobian) const override;
  std::optional<Eigen::Vector3d> Unproject(const Eigen::Vector2d& pixel) const override;
  double MaxIncidenceAngle() const override { return max_incidence_; }
  std::unique_ptr<CameraModel> Clone() const override;

 private:
  double xi_, alpha_, fx_, fy_, cx_, cy_;
  double w2_;  // valid where z > -w2 |p|
  double max_incidence_;
};

}  // namespace mcoo
