#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include <opencv2/core/mat.hpp>

#include "graph/geometry/rigid3.h"
#include "slam/rig/rig.h"
#include "slam/synthetic/world.h"

namespace mcoo::synthetic {

// Options of the ray caster. Photometric defaults give a mildly imperfect
// camera: per-camera gain, slow exposure drift, vignetting and noise.
struct RenderOptions {
  bool antialias = true;         // 2x2 supersampling of pixels on geometric edges
  bool motion_blur = false;      // integrate each pixel over the exposure
  int motion_blur_samples = 4;   // time samples per pixel with motion_blur, in [2, 16]
  double exposure_s = 0.008;     // exposure time; used with motion_blur
  double read_noise_dn = 1.0;    // std-dev of signal-independent noise, in 8-bit levels (DN)
  double shot_noise = 0.05;      // noise variance per DN of signal (photon noise)
  double gain_spread = 0.1;      // std-dev of the log gain between cameras
  double exposure_drift = 0.04;  // relative amplitude of each camera's slow auto-exposure drift
  double vignetting = 0.3;       // relative brightness loss at the lens's largest incidence angle
  int threads = 0;               // worker threads; 0 = all hardware threads
  // Memory for cached exact sub-pixel rays; larger rigs unproject sub-pixel
  // samples on the fly (same result, slower).
  size_t max_ray_cache_mb = 256;

  // Throws InputError naming the field that is out of range.
  void Check() const;
};

// One rendered camera image.
struct CameraImage {
  cv::Mat color;         // CV_8UC3, BGR; pixels outside the lens model's valid region are black
  cv::Mat instance_ids;  // CV_32SC1: object instance id at the pixel centre, -1 for none
};

// Ray casts the synthetic world through the exact camera models of a rig.
// Each pixel centre (and, on geometric edges, each of 2x2 sub-pixel samples)
// is unprojected once with CameraModel::Unproject, cached, and turned into a
// world ray per frame by world_from_body * body_from_cam. Deterministic:
// results depend on the seed, the frame index and the poses, not on threads.
class Renderer {
 public:
  // Keeps references to `world` and `rig`; both must outlive the renderer.
  Renderer(const SyntheticWorld& world, const Rig& rig, const RenderOptions& options,
           uint64_t seed);
  ~Renderer();
  Renderer(const Renderer&) = delete;
  Renderer& operator=(const Renderer&) = delete;

  // Renders every camera at one multi-frame into `images` (resized to the
  // rig; existing buffers of the right size are reused). `shutter_poses`
  // holds world_from_body at evenly spaced times across the exposure (one
  // pose without motion blur; the middle one gives the instance ids).
  // `frame_index` seeds the sensor noise. Not reentrant: one call at a time
  // per renderer (it reuses internal scratch buffers and its own threads).
  void Render(int64_t frame_index, double time_s, const std::vector<Rigid3d>& shutter_poses,
              std::vector<CameraImage>* images) const;

  // The exposure gain of a camera at a time (per-camera gain times drift).
  double CameraGain(size_t camera, double time_s) const;

  // The lens vignetting factor at a pixel (1 at the optical axis).
  double Vignetting(size_t camera, int x, int y) const;

  // Number of shutter samples the options ask for (1 without motion blur).
  int ShutterSamples() const { return options_.motion_blur ? options_.motion_blur_samples : 1; }

 private:
  struct CameraRays;
  struct Sample;
  struct Scratch;

  // Traces one ray. `hint` is the primitive the previous ray of the same
  // task hit (tested first, for speed); it is updated to this ray's.
  Sample Trace(const Eigen::Vector3f& origin, const Eigen::Vector3f& direction, float pixel_angle,
               int* hint) const;

  const SyntheticWorld& world_;
  const Rig& rig_;
  RenderOptions options_;
  uint64_t seed_;
  int threads_;
  std::vector<std::unique_ptr<CameraRays>> cameras_;
  std::vector<double> gains_;
  std::vector<double> drift_periods_s_;
  std::vector<double> drift_phases_;
  std::vector<float> gamma_table_;
  std::vector<float> haze_table_;
  std::unique_ptr<Scratch> scratch_;  // per-pixel radiance and surface keys of the last frame
};

}  // namespace mcoo::synthetic
