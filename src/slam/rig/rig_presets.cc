#include "slam/rig/rig_presets.h"

#include <cmath>

#include "graph/util/error.h"

namespace mcoo {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDegToRad = kPi / 180.0;

// A camera with the given focal length in pixels that reaches `half_fov` at
// `half_width` pixels from the principal point.
std::unique_ptr<CameraModel> MakeModel(const std::string& model, int width, int height,
                                       double half_fov_rad) {
  const double cx = width / 2.0 - 0.5;
  const double cy = height / 2.0 - 0.5;
  const double half_width = width / 2.0;
  if (model == "pinhole") {
    const double f = half_width / std::tan(half_fov_rad);
    return CreateCameraModel(ProjectionType::kPinhole, DistortionType::kRadtan, width, height,
                             {f, f, cx, cy}, {-0.02, 0.004, 0.0, 0.0});
  }
  if (model == "kb") {
    const double f = half_width / half_fov_rad;  // equidistant: r = f * theta
    return CreateCameraModel(ProjectionType::kPinhole, DistortionType::kEquidistant, width, height,
                             {f, f, cx, cy}, {0.01, -0.002, 0.0005, -0.0001});
  }
  if (model == "mei") {
    const double xi = 1.0;  // r = f * sin(theta) / (cos(theta) + xi)
    const double f = half_width * (std::cos(half_fov_rad) + xi) / std::sin(half_fov_rad);
    return CreateCameraModel(ProjectionType::kUnified, DistortionType::kRadtan, width, height,
                             {xi, f, f, cx, cy}, {-0.02, 0.003, 0.0, 0.0});
  }
  if (model == "ds") {
    const double xi = -0.2;
    const double alpha = 0.6;
    // Focal length from the projection of the edge ray with unit focal.
    const Eigen::Vector3d ray(std::sin(half_fov_rad), 0.0, std::cos(half_fov_rad));
    const double d1 = ray.norm();
    const double z1 = xi * d1 + ray.z();
    const double d2 = std::sqrt(ray.x() * ray.x() + z1 * z1);
    const double f = half_width * (alpha * d2 + (1 - alpha) * z1) / ray.x();
    return CreateCameraModel(ProjectionType::kDoubleSphere, DistortionType::kNone, width, height,
                             {xi, alpha, f, f, cx, cy}, {});
  }
  if (model == "eucm") {
    const double alpha = 0.6;
    const double beta = 1.1;
    const Eigen::Vector3d ray(std::sin(half_fov_rad), 0.0, std::cos(half_fov_rad));
    const double d = std::sqrt(beta * ray.x() * ray.x() + ray.z() * ray.z());
    const double f = half_width * (alpha * d + (1 - alpha) * ray.z()) / ray.x();
    return CreateCameraModel(ProjectionType::kEucm, DistortionType::kNone, width, height,
                             {alpha, beta, f, f, cx, cy}, {});
  }
  ThrowInputError("model",
                  "unknown lens model '" + model + "' (expected mei, kb, ds, eucm or pinhole)");
}

// body_from_cam for a camera at `position` looking along yaw (about body z,
// 0 = forward) and pitched down.
Rigid3d MountCamera(double yaw_rad, double pitch_down_rad, const Eigen::Vector3d& position) {
  // Camera looking forward along body x: z_cam = x_body, x_cam = -y_body, y_cam = -z_body.
  Eigen::Matrix3d body_from_forward_cam;
  body_from_forward_cam << 0, 0, 1, -1, 0, 0, 0, -1, 0;
  const Eigen::Matrix3d yaw =
      Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  // Pitch down = rotate about the camera's own x axis (pointing right).
  const Eigen::Matrix3d pitch =
      Eigen::AngleAxisd(-pitch_down_rad, Eigen::Vector3d::UnitX()).toRotationMatrix();
  return Rigid3d(Eigen::Quaterniond(yaw * body_from_forward_cam * pitch), position);
}

}  // namespace

void RigPresetOptions::Check() const {
  if (width < 16 || width > 8192) ThrowInputError("width", "must be in [16, 8192]");
  if (height < 16 || height > 8192) ThrowInputError("height", "must be in [16, 8192]");
  if (!std::isfinite(horizontal_fov_deg) || horizontal_fov_deg < 0 || horizontal_fov_deg > 250) {
    ThrowInputError("horizontal_fov_deg", "must be in (0, 250] (0 = preset default)");
  }
  if (camera_count < 0 || camera_count > 16) ThrowInputError("camera_count", "must be in [0, 16]");
  if (!std::isfinite(stereo_baseline_m) || stereo_baseline_m <= 0 || stereo_baseline_m > 10) {
    ThrowInputError("stereo_baseline_m", "must be in (0, 10]");
  }
  if (!std::isfinite(pitch_down_deg) || std::abs(pitch_down_deg) > 60) {
    ThrowInputError("pitch_down_deg", "must be in [-60, 60]");
  }
}

std::vector<std::string> RigPresetNames() { return {"surround4", "surround6", "stereo", "mono"}; }

Rig MakeRigPreset(const RigPresetOptions& options) {
  options.Check();
  const bool surround = options.preset == "surround4" || options.preset == "surround6";
  if (!surround && options.preset != "stereo" && options.preset != "mono") {
    ThrowInputError("preset", "unknown rig preset '" + options.preset +
                                  "' (expected surround4, surround6, stereo or mono)");
  }
  const std::string model = !options.model.empty() ? options.model : surround ? "mei" : "pinhole";
  double fov_deg = options.horizontal_fov_deg;
  if (fov_deg == 0) {
    fov_deg = options.preset == "surround4" ? 200.0 : options.preset == "surround6" ? 150.0 : 90.0;
  }
  if (model == "pinhole" && fov_deg > 150.0) fov_deg = 150.0;
  const double half_fov = fov_deg / 2.0 * kDegToRad;

  std::vector<RigCamera> cameras;
  auto add = [&](const std::string& name, double yaw_deg, double pitch_deg,
                 const Eigen::Vector3d& position) {
    RigCamera camera;
    camera.name = name;
    camera.model = MakeModel(model, options.width, options.height, half_fov);
    camera.body_from_cam = MountCamera(yaw_deg * kDegToRad, pitch_deg * kDegToRad, position);
    cameras.push_back(std::move(camera));
  };
  // Roof rig footprint: 2.0 m long, 1.0 m wide, centred on the body origin.
  const double pitch = options.pitch_down_deg;
  if (options.preset == "surround4" && options.camera_count == 0) {
    add("front", 0, pitch, {1.0, 0.0, 0.0});
    add("left", 90, pitch, {0.0, 0.5, 0.0});
    add("back", 180, pitch, {-1.0, 0.0, 0.0});
    add("right", -90, pitch, {0.0, -0.5, 0.0});
  } else if (options.preset == "surround6" && options.camera_count == 0) {
    add("front", 0, pitch, {1.0, 0.0, 0.0});
    add("front_left", 70, pitch, {0.8, 0.5, 0.0});
    add("back_left", 110, pitch, {-0.8, 0.5, 0.0});
    add("back", 180, pitch, {-1.0, 0.0, 0.0});
    add("back_right", -110, pitch, {-0.8, -0.5, 0.0});
    add("front_right", -70, pitch, {0.8, -0.5, 0.0});
  } else if (surround) {
    for (int k = 0; k < options.camera_count; ++k) {
      const double yaw = 360.0 * k / options.camera_count;
      const double yaw_rad = yaw * kDegToRad;
      add("cam" + std::to_string(k), yaw, pitch,
          {1.0 * std::cos(yaw_rad), 0.5 * std::sin(yaw_rad), 0.0});
    }
  } else if (options.preset == "stereo") {
    add("left", 0, 0, {0.0, options.stereo_baseline_m / 2.0, 0.0});
    add("right", 0, 0, {0.0, -options.stereo_baseline_m / 2.0, 0.0});
  } else {
    add("front", 0, 0, {0.0, 0.0, 0.0});
  }
  Rig rig(std::move(cameras));
  rig.set_body_up(Eigen::Vector3d::UnitZ());  // x forward, y left, z up
  return rig;
}

}  // namespace mcoo
