#pragma once

// The rendered object stream shared by object_rendered_test and
// bench/object_bench: the synthetic town ray cast through the surround rig,
// detections from the simulated Grounding DINO + SAM2 stage (masks of
// occluded objects, truncation, misses, false positives, label confusions,
// track switches) with its default error rates, ground-truth poses, and
// optionally the "map points" a SLAM run would pass inside each detection:
// surface points hit by rays through random pixels of the detection's box
// (object and background alike, as the pipeline takes every map point whose
// keypoint lies in the box), with depth noise.

#include <cmath>
#include <cstdint>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "objects/object_stream.h"
#include "slam/rig/rig_presets.h"
#include "slam/synthetic/drive.h"
#include "slam/synthetic/perception_sim.h"
#include "slam/synthetic/renderer.h"
#include "slam/synthetic/world.h"

namespace mcoo::objects::testing {

struct RenderedStreamOptions {
  int frames = 80;
  int keyframe_every = 2;
  // Map points per detection box: about one per `pixels_per_point` box
  // pixels, at most `max_points` (0 = no map points).
  double pixels_per_point = 300.0;
  int max_points = 40;
  double max_point_depth_m = 40.0;  // triangulated points farther than this do not exist
  double point_depth_noise = 0.01;  // relative depth error (std-dev)
  double point_noise_m = 0.02;      // isotropic error (std-dev)
  double point_cell_m = 0.15;       // points in one cell of this size share an id
  uint64_t seed = 3;
};

inline Stream MakeRenderedStream(const RenderedStreamOptions& options) {
  Stream stream;
  const synthetic::SyntheticWorld world{synthetic::WorldOptions{}};
  synthetic::DriveOptions drive_options;
  drive_options.frames = options.frames;
  const synthetic::Drive drive(world.roads(), drive_options);
  stream.rig = MakeRigPreset(RigPresetOptions{});
  stream.objects = world.objects();
  synthetic::RenderOptions render;
  render.antialias = false;  // only the instance ids are used
  const synthetic::Renderer renderer(world, stream.rig, render, 1);
  std::vector<std::string> labels;
  for (const synthetic::WorldObject& object : world.objects()) labels.push_back(object.class_name);
  synthetic::PerceptionSimulator simulator(stream.rig, labels, synthetic::PerceptionSimOptions{});
  std::mt19937_64 rng(options.seed);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  std::normal_distribution<double> normal(0.0, 1.0);
  std::vector<synthetic::CameraImage> images;
  for (int k = 0; k < options.frames; ++k) {
    const synthetic::DriveFrame& frame = drive.frames()[static_cast<size_t>(k)];
    renderer.Render(k, k / drive_options.rate_hz, {frame.world_from_body}, &images);
    std::vector<cv::Mat> ids;
    for (const synthetic::CameraImage& image : images) ids.push_back(image.instance_ids);
    FramePerception perception = simulator.Process(k, frame.timestamp_ns, ids);
    if (k % options.keyframe_every != 0) continue;
    StreamKeyframe keyframe;
    keyframe.id = k;
    keyframe.timestamp_ns = frame.timestamp_ns;
    keyframe.world_from_body = frame.world_from_body;
    keyframe.cameras = std::move(perception.cameras);
    keyframe.points.resize(keyframe.cameras.size());
    for (size_t c = 0; c < keyframe.cameras.size(); ++c) {
      const CameraPerception& camera = keyframe.cameras[c];
      stream.detections += static_cast<int>(camera.detections.size());
      const RigCamera& rig_camera = stream.rig.camera(static_cast<size_t>(camera.camera_index));
      const Rigid3d world_from_cam = frame.world_from_body * rig_camera.body_from_cam;
      for (const Detection& detection : camera.detections) {
        DetectionPoints inside;
        const double width = detection.bbox[2] - detection.bbox[0];
        const double height = detection.bbox[3] - detection.bbox[1];
        const int count =
            options.max_points <= 0
                ? 0
                : std::min(options.max_points,
                           static_cast<int>(width * height / options.pixels_per_point));
        for (int p = 0; p < count; ++p) {
          const Eigen::Vector2d pixel(detection.bbox[0] + width * uniform(rng),
                                      detection.bbox[1] + height * uniform(rng));
          const std::optional<Eigen::Vector3d> bearing = rig_camera.model->Unproject(pixel);
          if (!bearing) continue;
          const Eigen::Vector3d direction = world_from_cam.rotation * bearing->normalized();
          synthetic::Ray ray{world_from_cam.translation.cast<float>(), direction.cast<float>()};
          synthetic::Hit hit;
          if (!world.Intersect(ray, static_cast<float>(options.max_point_depth_m), &hit)) continue;
          const Eigen::Vector3d surface = world_from_cam.translation + hit.t * direction;
          const Eigen::Vector3d cell = (surface / options.point_cell_m).array().floor();
          const int64_t id = (static_cast<int64_t>(cell.x()) * 73856093) ^
                             (static_cast<int64_t>(cell.y()) * 19349663) ^
                             (static_cast<int64_t>(cell.z()) * 83492791);
          const Eigen::Vector3d noisy =
              surface + direction * (options.point_depth_noise * hit.t * normal(rng)) +
              options.point_noise_m * Eigen::Vector3d(normal(rng), normal(rng), normal(rng));
          inside.ids.push_back(id & 0x7fffffffffffLL);
          inside.positions.push_back(noisy);
        }
        keyframe.points[c].push_back(std::move(inside));
      }
    }
    stream.keyframes.push_back(std::move(keyframe));
  }
  const synthetic::PerceptionStats& stats = simulator.stats();
  stream.track_switches = static_cast<int>(stats.track_switches);
  stream.label_confusions = static_cast<int>(stats.label_confusions);
  return stream;
}

// A plain-text cache of a stream's keyframes (poses, perception JSON, map
// points), so that benchmark runs need not render again. The rig and the
// ground-truth objects are rebuilt from the same defaults.
inline void SaveStream(const Stream& stream, const std::string& path) {
  std::ofstream out(path);
  out.precision(17);
  out << stream.keyframes.size() << ' ' << stream.detections << ' ' << stream.track_switches << ' '
      << stream.label_confusions << '\n';
  for (const StreamKeyframe& kf : stream.keyframes) {
    const Rigid3d& p = kf.world_from_body;
    out << kf.id << ' ' << kf.timestamp_ns << ' ' << p.translation.transpose() << ' '
        << p.rotation.w() << ' ' << p.rotation.x() << ' ' << p.rotation.y() << ' ' << p.rotation.z()
        << '\n';
    FramePerception perception;
    perception.frame = kf.id;
    perception.cameras = kf.cameras;
    out << PerceptionToJson(perception) << '\n';
    for (const auto& camera : kf.points) {
      out << camera.size();
      for (const DetectionPoints& d : camera) {
        out << ' ' << d.ids.size();
        for (size_t i = 0; i < d.ids.size(); ++i) {
          out << ' ' << d.ids[i] << ' ' << d.positions[i].transpose();
        }
      }
      out << '\n';
    }
  }
}

// Loads a cache written by SaveStream; false when the file is missing.
inline bool LoadStream(const std::string& path, Stream* stream) {
  std::ifstream in(path);
  if (!in) return false;
  const synthetic::SyntheticWorld world{synthetic::WorldOptions{}};
  stream->rig = MakeRigPreset(RigPresetOptions{});
  stream->objects = world.objects();
  size_t keyframes = 0;
  in >> keyframes >> stream->detections >> stream->track_switches >> stream->label_confusions;
  for (size_t k = 0; k < keyframes; ++k) {
    StreamKeyframe kf;
    Eigen::Vector3d t;
    Eigen::Quaterniond q;
    in >> kf.id >> kf.timestamp_ns >> t.x() >> t.y() >> t.z() >> q.w() >> q.x() >> q.y() >> q.z();
    kf.world_from_body = Rigid3d(q, t);
    std::string line;
    std::getline(in, line);
    std::getline(in, line);
    FramePerception perception = ParsePerceptionJson(line, path);
    ResolvePerceptionCameras(&perception, stream->rig, path);
    kf.cameras = std::move(perception.cameras);
    kf.points.resize(kf.cameras.size());
    for (auto& camera : kf.points) {
      size_t detections = 0;
      in >> detections;
      camera.resize(detections);
      for (DetectionPoints& d : camera) {
        size_t n = 0;
        in >> n;
        d.ids.resize(n);
        d.positions.resize(n);
        for (size_t i = 0; i < n; ++i) {
          in >> d.ids[i] >> d.positions[i].x() >> d.positions[i].y() >> d.positions[i].z();
        }
      }
    }
    stream->keyframes.push_back(std::move(kf));
  }
  return static_cast<bool>(in);
}

}  // namespace mcoo::objects::testing
