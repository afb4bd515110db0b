#pragma once

#include <string>
#include <vector>

#include "slam/rig/rig.h"

namespace mcoo {

// Options for the built-in rig presets used by the synthetic world, the demo
// and the tests. Body frame: x forward, y left, z up; camera frames: z along
// the optical axis, x right, y down.
struct RigPresetOptions {
  // "surround4" (front/left/back/right fisheyes), "surround6" (front, back and
  // four corners), "stereo" (forward pinhole pair), "mono" (one forward camera).
  std::string preset = "surround4";
  // Lens model: "mei", "kb", "ds", "eucm" or "pinhole". Empty = the preset's
  // default (mei for the surround rigs, pinhole for stereo and mono).
  std::string model;
  int width = 640;   // image width in pixels
  int height = 480;  // image height in pixels
  // Horizontal field of view per camera in degrees; 0 = the preset's default
  // (200 for surround4, 150 for surround6, 90 for stereo and mono). Pinhole
  // cameras are capped at 150.
  double horizontal_fov_deg = 0.0;
  // Number of cameras for the surround presets; 0 = the preset's count (4 or
  // 6). Cameras are spread evenly in yaw when set.
  int camera_count = 0;
  double stereo_baseline_m = 0.5;  // distance between the stereo cameras
  double pitch_down_deg = 10.0;    // surround cameras look slightly down

  // Throws InputError naming the option that is out of range.
  void Check() const;
};

std::vector<std::string> RigPresetNames();

// Builds the preset rig; throws InputError for unknown presets or models.
Rig MakeRigPreset(const RigPresetOptions& options);

}  // namespace mcoo
