#include "slam/synthetic/renderer.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "graph/util/error.h"
#include "slam/synthetic/parallel.h"
#include "slam/synthetic/synthetic_math.h"

namespace mcoo::synthetic {
namespace {

constexpr float kFarM = 3000.0f;
constexpr int32_t kSkyKey = -3;
constexpr int32_t kGroundKey = -2;
constexpr int32_t kInvalidKey = -1;
constexpr int kRowsPerTask = 8;
// Linear radiance difference across a surface boundary above which a pixel is
// supersampled (about 5 levels of the 8-bit output at mid-grey).
constexpr float kEdgeContrast = 0.015f;
constexpr int kGammaTableSize = 4096;
constexpr int kHazeTableSize = 2048;
// Sub-pixel sample offsets of the 2x2 pattern.
constexpr float kSubOffsets[4][2] = {
    {-0.25f, -0.25f}, {0.25f, -0.25f}, {-0.25f, 0.25f}, {0.25f, 0.25f}};

Eigen::Vector3f Invalid() {
  return Eigen::Vector3f::Constant(std::numeric_limits<float>::quiet_NaN());
}

float AngleBetween(const Eigen::Vector3f& a, const Eigen::Vector3f& b) {
  return std::atan2(a.cross(b).norm(), a.dot(b));
}

// An approximately standard normal value from one 32-bit hash (sum of four
// uniform bytes, scaled to unit variance).
float NormalFromHash(uint32_t h) {
  const int sum = static_cast<int>(h & 0xffu) + static_cast<int>((h >> 8) & 0xffu) +
                  static_cast<int>((h >> 16) & 0xffu) + static_cast<int>(h >> 24);
  return (static_cast<float>(sum) - 510.0f) * (1.0f / 147.8f);
}

}  // namespace

void RenderOptions::Check() const {
  if (!(exposure_s >= 0.0 && exposure_s <= 0.1)) {
    ThrowInputError("exposure_s", "must be in [0, 0.1]");
  }
  if (!(read_noise_dn >= 0.0 && read_noise_dn <= 50.0)) {
    ThrowInputError("read_noise_dn", "must be in [0, 50]");
  }
  if (!(shot_noise >= 0.0 && shot_noise <= 10.0)) {
    ThrowInputError("shot_noise", "must be in [0, 10]");
  }
  if (!(gain_spread >= 0.0 && gain_spread <= 1.0)) {
    ThrowInputError("gain_spread", "must be in [0, 1]");
  }
  if (!(exposure_drift >= 0.0 && exposure_drift < 1.0)) {
    ThrowInputError("exposure_drift", "must be in [0, 1)");
  }
  if (!(vignetting >= 0.0 && vignetting < 1.0)) ThrowInputError("vignetting", "must be in [0, 1)");
  if (motion_blur_samples < 2 || motion_blur_samples > 16) {
    ThrowInputError("motion_blur_samples", "must be in [2, 16]");
  }
  if (threads < 0 || threads > 256) ThrowInputError("threads", "must be in [0, 256]");
}

// The exact rays of one camera, in the camera frame.
struct Renderer::CameraRays {
  int width = 0;
  int height = 0;
  std::vector<Eigen::Vector3f> center;  // per pixel; NaN outside the valid region
  std::vector<float> pixel_angle;       // angular size of the pixel, radians
  std::vector<float> vignette;          // brightness factor
  std::vector<Eigen::Vector3f> sub;     // 4 per pixel (kSubOffsets order); empty = not cached
  const CameraModel* model = nullptr;

  Eigen::Vector3f SubRay(int x, int y, int k) const {
    const size_t pixel = static_cast<size_t>(y) * width + x;
    if (!sub.empty()) return sub[4 * pixel + k];
    const std::optional<Eigen::Vector3d> bearing =
        model->Unproject(Eigen::Vector2d(x + kSubOffsets[k][0], y + kSubOffsets[k][1]));
    return bearing ? Eigen::Vector3f(bearing->cast<float>()) : Invalid();
  }
};

struct Renderer::Scratch {
  std::vector<std::vector<Rgb>> radiance;  // per camera, per pixel
  std::vector<std::vector<int32_t>> key;   // surface: primitive * 8 + face, or kSkyKey etc.
  std::vector<std::vector<float>> range;   // distance to the surface; +inf for the sky
};

struct Renderer::Sample {
  Rgb radiance = Rgb::Zero();
  int32_t instance = -1;
  int32_t key = kInvalidKey;
  float range = std::numeric_limits<float>::infinity();
};

Renderer::Renderer(const SyntheticWorld& world, const Rig& rig, const RenderOptions& options,
                   uint64_t seed)
    : world_(world),
      rig_(rig),
      options_(options),
      seed_(seed),
      threads_(WorkerCount(options.threads)),
      scratch_(std::make_unique<Scratch>()) {
  options_.Check();
  size_t pixels = 0;
  for (const RigCamera& camera : rig_.cameras()) {
    pixels += static_cast<size_t>(camera.model->width()) * camera.model->height();
  }
  const bool cache_sub = pixels * 4 * sizeof(Eigen::Vector3f) <= options_.max_ray_cache_mb << 20;

  for (size_t c = 0; c < rig_.size(); ++c) {
    const CameraModel& model = *rig_.camera(c).model;
    auto rays = std::make_unique<CameraRays>();
    rays->model = &model;
    rays->width = model.width();
    rays->height = model.height();
    const size_t count = static_cast<size_t>(rays->width) * rays->height;
    rays->center.assign(count, Invalid());
    rays->pixel_angle.assign(count, 0.0f);
    rays->vignette.assign(count, 0.0f);
    if (cache_sub && (options_.antialias || options_.motion_blur)) {
      rays->sub.assign(4 * count, Invalid());
    }
    const double max_angle = std::min(model.MaxIncidenceAngle(), 3.14159265358979);
    CameraRays* r = rays.get();
    ParallelFor(r->height, threads_, [&, r](int y) {
      for (int x = 0; x < r->width; ++x) {
        const size_t pixel = static_cast<size_t>(y) * r->width + x;
        const std::optional<Eigen::Vector3d> bearing = model.Unproject(Eigen::Vector2d(x, y));
        if (bearing) {
          r->center[pixel] = bearing->cast<float>();
          const double angle = std::acos(std::clamp(bearing->z(), -1.0, 1.0)) / max_angle;
          r->vignette[pixel] =
              static_cast<float>(std::max(0.0, 1.0 - options_.vignetting * angle * angle));
        }
        if (!r->sub.empty()) {
          for (int k = 0; k < 4; ++k) {
            const std::optional<Eigen::Vector3d> sub =
                model.Unproject(Eigen::Vector2d(x + kSubOffsets[k][0], y + kSubOffsets[k][1]));
            if (sub) r->sub[4 * pixel + k] = sub->cast<float>();
          }
        }
      }
    });
    // Angular pixel size from the neighbours (one-sided at the borders).
    for (int y = 0; y < r->height; ++y) {
      for (int x = 0; x < r->width; ++x) {
        const size_t pixel = static_cast<size_t>(y) * r->width + x;
        const Eigen::Vector3f& b = r->center[pixel];
        if (std::isnan(b.x())) continue;
        float sum = 0.0f;
        int n = 0;
        const int nx = x + 1 < r->width ? x + 1 : x - 1;
        const int ny = y + 1 < r->height ? y + 1 : y - 1;
        if (nx >= 0) {
          const Eigen::Vector3f& bx = r->center[static_cast<size_t>(y) * r->width + nx];
          if (!std::isnan(bx.x())) {
            sum += AngleBetween(b, bx);
            ++n;
          }
        }
        if (ny >= 0) {
          const Eigen::Vector3f& by = r->center[static_cast<size_t>(ny) * r->width + x];
          if (!std::isnan(by.x())) {
            sum += AngleBetween(b, by);
            ++n;
          }
        }
        r->pixel_angle[pixel] = n > 0 ? sum / n : 1e-3f;
      }
    }
    cameras_.push_back(std::move(rays));

    Random rng(Mix64(seed_, 0x6761696e00ULL + c));  // "gain"
    gains_.push_back(std::exp(options_.gain_spread * rng.Normal()));
    drift_periods_s_.push_back(rng.Uniform(15.0, 40.0));
    drift_phases_.push_back(rng.Uniform(0.0, 6.283185307179586));
  }

  haze_table_.resize(kHazeTableSize + 1);
  for (int i = 0; i <= kHazeTableSize; ++i) {
    const double distance = static_cast<double>(i) * kFarM / kHazeTableSize;
    haze_table_[i] =
        static_cast<float>(1.0 - std::exp(-distance / world_.lighting().haze_distance_m));
  }
  // 8-bit encoding (gamma 2.2) tabulated over sqrt(linear) for precision in the darks.
  gamma_table_.resize(kGammaTableSize + 1);
  for (int i = 0; i <= kGammaTableSize; ++i) {
    const double q = static_cast<double>(i) / kGammaTableSize;
    gamma_table_[i] = static_cast<float>(255.0 * std::pow(q * q, 1.0 / 2.2));
  }
}

Renderer::~Renderer() = default;

double Renderer::CameraGain(size_t camera, double time_s) const {
  return gains_.at(camera) *
         (1.0 +
          options_.exposure_drift * std::sin(6.283185307179586 * time_s / drift_periods_s_[camera] +
                                             drift_phases_[camera]));
}

double Renderer::Vignetting(size_t camera, int x, int y) const {
  const CameraRays& rays = *cameras_.at(camera);
  return rays.vignette.at(static_cast<size_t>(y) * rays.width + x);
}

Renderer::Sample Renderer::Trace(const Eigen::Vector3f& origin, const Eigen::Vector3f& direction,
                                 float pixel_angle, int* hint) const {
  Sample sample;
  Ray ray{origin, direction};
  Hit hit;
  const Lighting& lighting = world_.lighting();
  const bool found = world_.Intersect(ray, kFarM, &hit, *hint);
  *hint = found ? hit.primitive : -1;
  if (!found) {
    sample.radiance = SkyRadiance(lighting, direction, world_.texture_seed());
    sample.key = kSkyKey;
    return sample;
  }
  Eigen::Vector3f normal = world_.Normal(hit);
  float facing = normal.dot(direction);
  if (facing > 0.0f) {
    normal = -normal;  // seen from behind: shade the visible side
    facing = -facing;
  }
  const float footprint = hit.t * pixel_angle / std::sqrt(std::max(-facing, 0.05f));
  const Rgb albedo = world_.Albedo(hit, footprint);
  if (hit.primitive >= 0) {
    const Primitive& primitive = world_.primitives()[hit.primitive];
    sample.instance = primitive.object_id;
    sample.key = hit.primitive * 8 + hit.part;
    sample.radiance =
        primitive.material == Material::kLamp ? albedo : Rgb(albedo * Irradiance(lighting, normal));
  } else {
    sample.key = kGroundKey;
    sample.radiance = albedo * Irradiance(lighting, normal);
  }
  // Haze, 1 - exp(-t / haze_distance), from a table (exact to 1e-5).
  const float position = std::min(hit.t, kFarM) * (static_cast<float>(kHazeTableSize) / kFarM);
  const int i = std::min(kHazeTableSize - 1, static_cast<int>(position));
  const float haze =
      haze_table_[i] + (position - static_cast<float>(i)) * (haze_table_[i + 1] - haze_table_[i]);
  sample.radiance += (lighting.sky_horizon - sample.radiance) * haze;
  sample.range = hit.t;
  return sample;
}

void Renderer::Render(int64_t frame_index, double time_s, const std::vector<Rigid3d>& shutter_poses,
                      std::vector<CameraImage>* images_out) const {
  if (shutter_poses.empty()) {
    throw std::invalid_argument("Renderer::Render needs at least one pose");
  }
  const size_t num_cameras = cameras_.size();
  const int shutter = static_cast<int>(shutter_poses.size());
  const bool blur = shutter > 1;
  const int middle = shutter / 2;

  // Camera centres and orientations in the world at each shutter sample.
  std::vector<std::vector<Eigen::Matrix3f>> world_from_cam(num_cameras);
  std::vector<std::vector<Eigen::Vector3f>> centre(num_cameras);
  for (size_t c = 0; c < num_cameras; ++c) {
    for (const Rigid3d& world_from_body : shutter_poses) {
      const Rigid3d pose = world_from_body * rig_.camera(c).body_from_cam;
      world_from_cam[c].push_back(pose.rotation.toRotationMatrix().cast<float>());
      centre[c].push_back(pose.translation.cast<float>());
    }
  }

  Scratch& scratch = *scratch_;
  scratch.radiance.resize(num_cameras);
  scratch.key.resize(num_cameras);
  scratch.range.resize(num_cameras);
  std::vector<CameraImage>& images = *images_out;
  images.resize(num_cameras);
  std::vector<int> first_task(num_cameras + 1, 0);
  for (size_t c = 0; c < num_cameras; ++c) {
    const CameraRays& rays = *cameras_[c];
    const size_t count = static_cast<size_t>(rays.width) * rays.height;
    scratch.radiance[c].resize(count);
    scratch.key[c].resize(count);
    if (blur) scratch.range[c].resize(count);
    images[c].color.create(rays.height, rays.width, CV_8UC3);
    images[c].instance_ids.create(rays.height, rays.width, CV_32SC1);
    first_task[c + 1] = first_task[c] + (rays.height + kRowsPerTask - 1) / kRowsPerTask;
  }
  auto locate = [&](int task, size_t* camera, int* row_begin, int* row_end) {
    size_t c = 0;
    while (task >= first_task[c + 1]) ++c;
    *camera = c;
    *row_begin = (task - first_task[c]) * kRowsPerTask;
    *row_end = std::min(cameras_[c]->height, *row_begin + kRowsPerTask);
  };
  const int tasks = first_task[num_cameras];

  // Pass 1: the pixel centres at the middle of the exposure.
  ParallelFor(tasks, threads_, [&](int task) {
    size_t c;
    int y0;
    int y1;
    locate(task, &c, &y0, &y1);
    const CameraRays& rays = *cameras_[c];
    const Eigen::Matrix3f& rotation = world_from_cam[c][middle];
    const Eigen::Vector3f& origin = centre[c][middle];
    std::vector<Rgb>& radiance = scratch.radiance[c];
    std::vector<int32_t>& keys = scratch.key[c];
    int hint = -1;
    for (int y = y0; y < y1; ++y) {
      int32_t* ids = images[c].instance_ids.ptr<int32_t>(y);
      for (int x = 0; x < rays.width; ++x) {
        const size_t pixel = static_cast<size_t>(y) * rays.width + x;
        const Eigen::Vector3f& bearing = rays.center[pixel];
        if (std::isnan(bearing.x())) {
          ids[x] = -1;
          keys[pixel] = kInvalidKey;
          continue;
        }
        const Sample sample = Trace(origin, rotation * bearing, rays.pixel_angle[pixel], &hint);
        radiance[pixel] = sample.radiance;
        keys[pixel] = sample.key;
        if (blur) scratch.range[c][pixel] = sample.range;
        ids[x] = sample.instance;
      }
    }
  });

  // Pass 2: supersampling (edges, or everything under motion blur), then the
  // sensor: gain, vignetting, gamma, noise.
  ParallelFor(tasks, threads_, [&](int task) {
    size_t c;
    int y0;
    int y1;
    locate(task, &c, &y0, &y1);
    const CameraRays& rays = *cameras_[c];
    const std::vector<Rgb>& radiance_buffer = scratch.radiance[c];
    const std::vector<int32_t>& keys = scratch.key[c];
    const float gain = static_cast<float>(CameraGain(c, time_s));
    const uint32_t noise_seed =
        static_cast<uint32_t>(Mix64(Mix64(seed_, frame_index), 0x6e6f697365ULL + c));
    const float read2 = static_cast<float>(options_.read_noise_dn * options_.read_noise_dn);
    const float shot = static_cast<float>(options_.shot_noise);
    const bool noise = read2 > 0.0f || shot > 0.0f;
    int hint = -1;
    for (int y = y0; y < y1; ++y) {
      uint8_t* out = images[c].color.ptr<uint8_t>(y);
      for (int x = 0; x < rays.width; ++x) {
        const size_t pixel = static_cast<size_t>(y) * rays.width + x;
        const int32_t key = keys[pixel];
        if (key == kInvalidKey) {
          uint8_t* black = out + 3 * static_cast<ptrdiff_t>(x);
          black[0] = black[1] = black[2] = 0;
          continue;
        }
        Rgb radiance = radiance_buffer[pixel];
        bool supersample = false;
        if (!blur && options_.antialias) {
          // A geometric edge: a neighbour shows another surface of visibly
          // different radiance (or lies outside the lens).
          auto differs = [&](size_t other) {
            return keys[other] != key &&
                   (keys[other] == kInvalidKey ||
                    (radiance_buffer[other] - radiance).abs().maxCoeff() > kEdgeContrast);
          };
          supersample = (x > 0 && differs(pixel - 1)) ||
                        (x + 1 < rays.width && differs(pixel + 1)) ||
                        (y > 0 && differs(pixel - rays.width)) ||
                        (y + 1 < rays.height && differs(pixel + rays.width));
        }
        if (blur) {
          // How far the surface seen at the pixel centre moves across the
          // exposure, in pixels; each time sample filters its share of it.
          const Eigen::Vector3f direction = world_from_cam[c][middle] * rays.center[pixel];
          const float range = std::min(scratch.range[c][pixel], 1e4f);
          const Eigen::Vector3f point = centre[c][middle] + range * direction;
          const Eigen::Vector3f first = world_from_cam[c][0].transpose() * (point - centre[c][0]);
          const Eigen::Vector3f last =
              world_from_cam[c][shutter - 1].transpose() * (point - centre[c][shutter - 1]);
          const float motion_px =
              AngleBetween(first, last) / std::max(rays.pixel_angle[pixel], 1e-6f);
          const float footprint_scale = std::max(0.5f, motion_px / static_cast<float>(shutter));
          radiance = Rgb::Zero();
          const uint32_t order = HashU32(static_cast<uint32_t>(pixel) ^ noise_seed);
          for (int k = 0; k < shutter; ++k) {
            // Times stratified over the exposure, paired with the 2x2
            // offsets in a per-pixel order.
            const Eigen::Vector3f bearing = rays.SubRay(x, y, k % 4);
            if (std::isnan(bearing.x())) continue;  // outside the lens: black
            const int s = static_cast<int>((k + order) % static_cast<uint32_t>(shutter));
            radiance += Trace(centre[c][s], world_from_cam[c][s] * bearing,
                              footprint_scale * rays.pixel_angle[pixel], &hint)
                            .radiance;
          }
          radiance *= 1.0f / static_cast<float>(shutter);
        } else if (supersample) {
          radiance = Rgb::Zero();
          for (int k = 0; k < 4; ++k) {
            const Eigen::Vector3f bearing = rays.SubRay(x, y, k);
            if (std::isnan(bearing.x())) continue;  // outside the lens: black
            radiance += Trace(centre[c][middle], world_from_cam[c][middle] * bearing,
                              0.5f * rays.pixel_angle[pixel], &hint)
                            .radiance;
          }
          radiance *= 0.25f;
        }
        const float exposure = gain * rays.vignette[pixel];
        for (int channel = 0; channel < 3; ++channel) {
          // BGR output from RGB radiance.
          const float linear = std::clamp(radiance[2 - channel] * exposure, 0.0f, 1.0f);
          const float q = std::sqrt(linear) * kGammaTableSize;
          const int i = std::min(kGammaTableSize - 1, static_cast<int>(q));
          const float f = q - static_cast<float>(i);
          float dn = gamma_table_[i] + f * (gamma_table_[i + 1] - gamma_table_[i]);
          if (noise) {
            const float sigma = std::sqrt(read2 + shot * dn);
            dn += sigma *
                  NormalFromHash(Hash(noise_seed, static_cast<uint32_t>(3 * pixel + channel)));
          }
          out[3 * static_cast<ptrdiff_t>(x) + channel] =
              static_cast<uint8_t>(std::clamp(dn + 0.5f, 0.0f, 255.0f));
        }
      }
    }
  });
}

}  // namespace mcoo::synthetic
