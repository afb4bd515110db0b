#include "slam/camera/camera_model.h"

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <utility>

#include "graph/util/error.h"
#include "graph/util/string_util.h"
#include "slam/camera/double_sphere_camera.h"
#include "slam/camera/eucm_camera.h"
#include "slam/camera/kannala_brandt_camera.h"
#include "slam/camera/pinhole_camera.h"
#include "slam/camera/unified_camera.h"

namespace mcoo {
namespace {

constexpr char kIntrinsics[] = "intrinsics";
constexpr char kDistortion[] = "distortion_coeffs";

// Parameter names in Kalibr order, used in error messages.
std::vector<std::string> IntrinsicNames(ProjectionType projection) {
  switch (projection) {
    case ProjectionType::kPinhole:
      return {"fx", "fy", "cx", "cy"};
    case ProjectionType::kUnified:
      return {"xi", "fx", "fy", "cx", "cy"};
    case ProjectionType::kDoubleSphere:
      return {"xi", "alpha", "fx", "fy", "cx", "cy"};
    case ProjectionType::kEucm:
      return {"alpha", "beta", "fx", "fy", "cx", "cy"};
  }
  return {};
}

std::vector<std::string> DistortionNames(DistortionType distortion) {
  switch (distortion) {
    case DistortionType::kNone:
      return {};
    case DistortionType::kRadtan:
      return {"k1", "k2", "p1", "p2"};
    case DistortionType::kEquidistant:
      return {"k1", "k2", "k3", "k4"};
  }
  return {};
}

std::string JoinNames(const std::vector<std::string>& names) {
  std::string joined = "[";
  for (size_t i = 0; i < names.size(); ++i) {
    if (i > 0) joined += ' ';
    joined += names[i];
  }
  return joined + "]";
}

// The shortest %g form that reads back as the same double ("0.1", not
// "0.10000000000000001").
std::string FormatNumber(double value) {
  char buffer[32];
  for (int precision = 6; precision <= 17; ++precision) {
    std::snprintf(buffer, sizeof(buffer), "%.*g", precision, value);
    if (!std::isfinite(value) || std::strtod(buffer, nullptr) == value) break;
  }
  return buffer;
}

void CheckCount(const char* field, std::string_view model, const std::vector<std::string>& names,
                const std::vector<double>& values) {
  if (values.size() == names.size()) return;
  ThrowInputError(field, std::string(model) + " expects " + std::to_string(names.size()) +
                             " values " + JoinNames(names) + ", got " +
                             std::to_string(values.size()));
}

void CheckFinite(const char* field, const std::vector<std::string>& names,
                 const std::vector<double>& values) {
  for (size_t i = 0; i < values.size(); ++i) {
    if (!std::isfinite(values[i])) {
      ThrowInputError(field, names[i] + " must be finite, got " + FormatNumber(values[i]));
    }
  }
}

void CheckPositive(const std::string& name, double value) {
  if (!(value > 0.0)) {
    ThrowInputError(kIntrinsics, name + " must be > 0, got " + FormatNumber(value));
  }
}

void CheckInRange(const std::string& name, double value, double lo, double hi) {
  if (!(value >= lo && value <= hi)) {
    ThrowInputError(kIntrinsics, name + " must be in [" + FormatNumber(lo) + ", " +
                                     FormatNumber(hi) + "], got " + FormatNumber(value));
  }
}

}  // namespace

std::string_view ProjectionName(ProjectionType type) {
  switch (type) {
    case ProjectionType::kPinhole:
      return "pinhole";
    case ProjectionType::kUnified:
      return "omni";
    case ProjectionType::kDoubleSphere:
      return "ds";
    case ProjectionType::kEucm:
      return "eucm";
  }
  return "unknown";
}

std::string_view DistortionName(DistortionType type) {
  switch (type) {
    case DistortionType::kNone:
      return "none";
    case DistortionType::kRadtan:
      return "radtan";
    case DistortionType::kEquidistant:
      return "equidistant";
  }
  return "unknown";
}

std::optional<ProjectionType> ParseProjection(std::string_view name) {
  const std::string key = ToLower(Trim(name));
  if (key == "pinhole") return ProjectionType::kPinhole;
  if (key == "omni" || key == "mei" || key == "unified") return ProjectionType::kUnified;
  if (key == "ds" || key == "double_sphere") return ProjectionType::kDoubleSphere;
  if (key == "eucm") return ProjectionType::kEucm;
  return std::nullopt;
}

std::optional<DistortionType> ParseDistortion(std::string_view name) {
  const std::string key = ToLower(Trim(name));
  if (key == "none") return DistortionType::kNone;
  if (key == "radtan" || key == "plumb_bob") return DistortionType::kRadtan;
  if (key == "equidistant" || key == "equi" || key == "kannala_brandt" || key == "fisheye") {
    return DistortionType::kEquidistant;
  }
  return std::nullopt;
}

CameraModel::CameraModel(ProjectionType projection, DistortionType distortion, int width,
                         int height, std::vector<double> intrinsics,
                         std::vector<double> distortion_coeffs)
    : projection_(projection),
      distortion_(distortion),
      width_(width),
      height_(height),
      intrinsics_(std::move(intrinsics)),
      distortion_coeffs_(std::move(distortion_coeffs)) {}

std::string CameraModel::Name() const {
  return std::string(ProjectionName(projection_)) + "-" + std::string(DistortionName(distortion_));
}

bool CameraModel::InImage(const Eigen::Vector2d& pixel, double border_px) const {
  // Pixel i covers [i - 0.5, i + 0.5), so the image spans [-0.5, size - 0.5).
  return pixel.x() >= border_px - 0.5 && pixel.x() < width_ - 0.5 - border_px &&
         pixel.y() >= border_px - 0.5 && pixel.y() < height_ - 0.5 - border_px;
}

bool CameraModel::IsVisible(const Eigen::Vector3d& point_in_cam, double border_px) const {
  const std::optional<Eigen::Vector2d> pixel = Project(point_in_cam);
  return pixel.has_value() && InImage(*pixel, border_px);
}

double CameraModel::IncidenceAngle(const Eigen::Vector3d& point_in_cam) {
  return std::atan2(point_in_cam.head<2>().norm(), point_in_cam.z());
}

std::optional<size_t> ExpectedIntrinsicsCount(ProjectionType projection) {
  const size_t count = IntrinsicNames(projection).size();
  return count > 0 ? std::optional<size_t>(count) : std::nullopt;
}

std::optional<size_t> ExpectedDistortionCount(DistortionType distortion) {
  switch (distortion) {
    case DistortionType::kNone:
    case DistortionType::kRadtan:
    case DistortionType::kEquidistant:
      return DistortionNames(distortion).size();
  }
  return std::nullopt;
}

bool IsSupportedCombination(ProjectionType projection, DistortionType distortion) {
  switch (projection) {
    case ProjectionType::kPinhole:
      return true;
    case ProjectionType::kUnified:
      return distortion == DistortionType::kNone || distortion == DistortionType::kRadtan;
    case ProjectionType::kDoubleSphere:
    case ProjectionType::kEucm:
      return distortion == DistortionType::kNone;
  }
  return false;
}

std::unique_ptr<CameraModel> CreateCameraModel(ProjectionType projection, DistortionType distortion,
                                               int width, int height,
                                               std::vector<double> intrinsics,
                                               std::vector<double> distortion_coeffs) {
  const std::string_view projection_name = ProjectionName(projection);
  const std::string_view distortion_name = DistortionName(distortion);
  if (!IsSupportedCombination(projection, distortion)) {
    std::string supported;
    for (const DistortionType candidate :
         {DistortionType::kNone, DistortionType::kRadtan, DistortionType::kEquidistant}) {
      if (!IsSupportedCombination(projection, candidate)) continue;
      if (!supported.empty()) supported += ", ";
      supported += DistortionName(candidate);
    }
    ThrowInputError("distortion_model", std::string(projection_name) + " does not support " +
                                            std::string(distortion_name) +
                                            " (supported: " + supported + ")");
  }
  if (width <= 0 || height <= 0) {
    ThrowInputError("resolution", "width and height must be > 0, got " + std::to_string(width) +
                                      "x" + std::to_string(height));
  }
  const std::vector<std::string> intrinsic_names = IntrinsicNames(projection);
  const std::vector<std::string> distortion_names = DistortionNames(distortion);
  CheckCount(kIntrinsics, projection_name, intrinsic_names, intrinsics);
  CheckCount(kDistortion, distortion_name, distortion_names, distortion_coeffs);
  CheckFinite(kIntrinsics, intrinsic_names, intrinsics);
  CheckFinite(kDistortion, distortion_names, distortion_coeffs);

  // Focal lengths are the two entries before cx cy in every layout.
  const size_t fx_index = intrinsics.size() - 4;
  CheckPositive("fx", intrinsics[fx_index]);
  CheckPositive("fy", intrinsics[fx_index + 1]);
  switch (projection) {
    case ProjectionType::kPinhole:
      break;
    case ProjectionType::kUnified:
      if (!(intrinsics[0] >= 0.0)) {
        ThrowInputError(kIntrinsics, "xi must be >= 0, got " + FormatNumber(intrinsics[0]));
      }
      break;
    case ProjectionType::kDoubleSphere:
      CheckInRange("xi", intrinsics[0], -1.0, 1.0);
      CheckInRange("alpha", intrinsics[1], 0.0, 1.0);
      break;
    case ProjectionType::kEucm:
      CheckInRange("alpha", intrinsics[0], 0.0, 1.0);
      CheckPositive("beta", intrinsics[1]);
      break;
  }

  switch (projection) {
    case ProjectionType::kPinhole:
      if (distortion == DistortionType::kEquidistant) {
        return std::make_unique<KannalaBrandtCamera>(width, height, std::move(intrinsics),
                                                     std::move(distortion_coeffs));
      }
      return std::make_unique<PinholeCamera>(distortion, width, height, std::move(intrinsics),
                                             std::move(distortion_coeffs));
    case ProjectionType::kUnified:
      return std::make_unique<UnifiedCamera>(distortion, width, height, std::move(intrinsics),
                                             std::move(distortion_coeffs));
    case ProjectionType::kDoubleSphere:
      return std::make_unique<DoubleSphereCamera>(width, height, std::move(intrinsics));
    case ProjectionType::kEucm:
      return std::make_unique<EucmCamera>(width, height, std::move(intrinsics));
  }
  ThrowInputError("camera_model", "unknown projection");
}

}  // namespace mcoo
