#pragma once

#include <memory>
#include <optional>
#include <vector>

#include <Eigen/Core>

#include "slam/camera/camera_model.h"
#include "slam/camera/pinhole_camera.h"

namespace mcoo {

// Unified (MEI) omnidirectional model as in Kalibr "omni" and OpenCV
// cv::omnidir: the point is put on the unit sphere, shifted by xi along the
// axis, then projected by a pinhole with optional radtan distortion:
// m = (xs, ys) / (zs + xi), pixel = f * radtan(m) + c.
//
// Valid where the map is defined and injective: zs > -min(xi, 1/xi) (for
// xi <= 1 the shifted point must stay in front, for xi > 1 the radius
// sin(t) / (cos(t) + xi) must still grow with the angle t), and inside the
// radius where radtan is monotonic. Build it with CreateCameraModel.
class UnifiedCamera final : public CameraModel {
 public:
  // intrinsics [xi fx fy cx cy]; distortion_coeffs [] or [k1 k2 p1 p2].
  UnifiedCamera(DistortionType distortion, int width, int height, std::vector<double> intrinsics,
                std::vector<double> distortion_coeffs);

  std::optional<Eigen::Vector2d> Project(const Eigen::Vector3d& point_in_cam) const override;
  std::optional<Eigen::Vector2d> ProjectWithJacobian(
      const Eigen::Vector3d& point_in_cam, Eigen::Matrix<double, 2, 3>* jacobian) const override;
  std::optional<Eigen::Vector3d> Unproject(const Eigen::Vector2d& pixel) const override;
  double MaxIncidenceAngle() const override { return max_incidence_; }
  std::unique_ptr<CameraModel> Clone() const override;

 private:
  // Lifts an undistorted normalized point to the unit sphere; nullopt
  // outside the image of the valid domain.
  std::optional<Eigen::Vector3d> Lift(const Eigen::Vector2d& normalized) const;

  double xi_, fx_, fy_, cx_, cy_;
  RadtanDistortion radtan_;
  double min_cos_incidence_;  // -min(xi, 1/xi): valid where z / |p| is larger
  double max_incidence_;
};

}  // namespace mcoo
