#pragma once

#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>

namespace mcoo {

// The projection family of a camera, named as in Kalibr's `camera_model`.
enum class ProjectionType {
  kPinhole,       // "pinhole": x = f * X/Z + c
  kUnified,       // "omni": unified / MEI model with mirror parameter xi
  kDoubleSphere,  // "ds": double sphere (Usenko et al. 2018)
  kEucm,          // "eucm": extended unified camera model (Khomutenko et al. 2016)
};

// The lens distortion, named as in Kalibr's `distortion_model`.
enum class DistortionType {
  kNone,         // "none"
  kRadtan,       // "radtan": k1 k2 p1 p2 (OpenCV plumb bob without k3)
  kEquidistant,  // "equidistant": Kannala-Brandt k1..k4 (OpenCV cv::fisheye)
};

std::string_view ProjectionName(ProjectionType type);  // "pinhole", "omni", "ds", "eucm"
std::string_view DistortionName(DistortionType type);  // "none", "radtan", "equidistant"
std::optional<ProjectionType> ParseProjection(std::string_view name);  // accepts Kalibr names
std::optional<DistortionType> ParseDistortion(std::string_view name);

// A calibrated camera: intrinsics, distortion and image size. Pixel
// coordinates have the origin at the centre of the top-left pixel.
//
// Parameter layouts (Kalibr order: `intrinsics` then `distortion_coeffs`):
//   pinhole + none:        intrinsics [fx fy cx cy]
//   pinhole + radtan:      intrinsics [fx fy cx cy], distortion [k1 k2 p1 p2]
//   pinhole + equidistant: intrinsics [fx fy cx cy], distortion [k1 k2 k3 k4]
//   omni + none|radtan:    intrinsics [xi fx fy cx cy], distortion [] | [k1 k2 p1 p2]
//   ds + none:             intrinsics [xi alpha fx fy cx cy]
//   eucm + none:           intrinsics [alpha beta fx fy cx cy]
class CameraModel {
 public:
  virtual ~CameraModel() = default;

  ProjectionType projection() const { return projection_; }
  DistortionType distortion() const { return distortion_; }
  // "pinhole-radtan", "pinhole-equidistant", "omni-radtan", "ds-none", ...
  std::string Name() const;
  int width() const { return width_; }
  int height() const { return height_; }
  const std::vector<double>& intrinsics() const { return intrinsics_; }
  const std::vector<double>& distortion_coeffs() const { return distortion_coeffs_; }

  // Projects a point in the camera frame (z along the optical axis) to a
  // pixel. Returns nullopt where the model is not defined or not injective:
  // behind a pinhole, beyond the model's maximum incidence angle, at the
  // projection centre. Does not check the image bounds (see InImage).
  virtual std::optional<Eigen::Vector2d> Project(const Eigen::Vector3d& point_in_cam) const = 0;

  // As Project, and writes the analytic 2x3 Jacobian d(pixel)/d(point) when
  // `jacobian` is not null and the projection is valid.
  virtual std::optional<Eigen::Vector2d> ProjectWithJacobian(
      const Eigen::Vector3d& point_in_cam, Eigen::Matrix<double, 2, 3>* jacobian) const = 0;

  // Returns the unit bearing (in the camera frame) of the ray through a pixel,
  // or nullopt where the pixel lies outside the model's image of the valid
  // domain. Fisheye models return bearings beyond 90 degrees off-axis (z < 0).
  virtual std::optional<Eigen::Vector3d> Unproject(const Eigen::Vector2d& pixel) const = 0;

  // The largest angle between the optical axis and a ray that the model
  // projects validly, in radians (pi/2 or less for pinhole; more for fisheye).
  virtual double MaxIncidenceAngle() const = 0;

  // True when the pixel lies inside the image, at least `border_px` from the edge.
  bool InImage(const Eigen::Vector2d& pixel, double border_px = 0.0) const;

  // True when the point projects validly and lands inside the image.
  bool IsVisible(const Eigen::Vector3d& point_in_cam, double border_px = 0.0) const;

  // Angle between the optical axis and the ray through `point_in_cam`.
  static double IncidenceAngle(const Eigen::Vector3d& point_in_cam);

  virtual std::unique_ptr<CameraModel> Clone() const = 0;

 protected:
  CameraModel(ProjectionType projection, DistortionType distortion, int width, int height,
              std::vector<double> intrinsics, std::vector<double> distortion_coeffs);

 private:
  ProjectionType projection_;
  DistortionType distortion_;
  int width_;
  int height_;
  std::vector<double> intrinsics_;
  std::vector<double> distortion_coeffs_;
};

// Number of intrinsics / distortion coefficients a model takes; nullopt for an
// unsupported combination (for example ds + radtan).
std::optional<size_t> ExpectedIntrinsicsCount(ProjectionType projection);
std::optional<size_t> ExpectedDistortionCount(DistortionType distortion);
bool IsSupportedCombination(ProjectionType projection, DistortionType distortion);

// Creates a camera. Throws InputError (naming the field) on an unsupported
// combination, a wrong parameter count, non-finite or out-of-range parameters
// (focal lengths <= 0, xi < 0, alpha outside its range, beta <= 0) or a
// non-positive resolution.
std::unique_ptr<CameraModel> CreateCameraModel(ProjectionType projection, DistortionType distortion,
                                               int width, int height,
                                               std::vector<double> intrinsics,
                                               std::vector<double> distortion_coeffs);

}  // namespace mcoo
