#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "slam/rig/rig.h"

namespace mcoo {

// Reads a Kalibr camchain YAML (cam0..camN-1 with camera_model, intrinsics,
// distortion_model, distortion_coeffs, resolution, optional T_cn_cnm1,
// T_cam_imu, rostopic) extended with optional per-camera `T_body_cam` (4x4,
// body_from_cam), `name` and `mask` (image path, relative to the YAML file).
//
// Body frame: a camera's T_body_cam wins; otherwise, when cam0 has T_cam_imu
// the body is the IMU (body_from_cam = T_cam_imu^-1 for every camera that has
// one); otherwise the body is cam0 and T_cn_cnm1 chains the rest. Throws
// InputError naming the file, camera and field on malformed input.
Rig ReadRigYaml(const std::filesystem::path& path);

// Parses the same format from a string; `source` names it in errors.
Rig ParseRigYaml(const std::string& yaml_text, const std::string& source,
                 const std::filesystem::path& base_dir = {});

// Writes rig.yaml in the Kalibr-compatible format above (always with
// T_body_cam, plus T_cn_cnm1 so Kalibr tools can read it back).
void WriteRigYaml(const Rig& rig, const std::filesystem::path& path);
std::string RigToYaml(const Rig& rig, const std::filesystem::path& base_dir = {});

// Reads one EuRoC/ASL camera `sensor.yaml` (T_BS body_from_sensor as
// rows/cols/data, resolution, camera_model, intrinsics, distortion_model,
// distortion_coefficients) as a camera named `name`.
RigCamera ReadEurocSensorYaml(const std::filesystem::path& path, const std::string& name);

}  // namespace mcoo

namespace mcoo {

// Reads one camera from an OpenCV calibration file (cv::FileStorage YAML/XML
// with `camera_matrix`, `dist_coeffs` and optional `xi`, `resolution` or
// `image_width`/`image_height`). Four coefficients mean cv::fisheye
// (Kannala-Brandt) unless `distortion_model` overrides, five or more mean the
// plumb-bob model (k3 and beyond must be zero); `xi` means cv::omnidir (MEI).
// The camera sits at the body origin: such files carry no extrinsics.
RigCamera ReadOpenCvCameraYaml(const std::filesystem::path& path, const std::string& name,
                               std::optional<DistortionType> distortion_model = std::nullopt);

// Loads a rig from whatever the user points at: a camchain/rig YAML, a single
// EuRoC sensor.yaml, a folder holding rig.yaml, or a EuRoC/ASL folder (mav0 or
// its parent) whose camK/sensor.yaml files become cameras K, or a single
// OpenCV calibration file.
Rig LoadRig(const std::filesystem::path& path);

}  // namespace mcoo
