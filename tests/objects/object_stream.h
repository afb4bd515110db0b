#pragma once

// A synthetic perception stream for the object tests: the ground-truth
// ellipsoids of the synthetic town, seen along the synthetic drive by the
// surround rig, outlined exactly (contour generator projected through the
// lens), with tracker ids, view groups and injected detector errors.

#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <random>
#include <set>
#include <string>
#include <vector>

#include "objects/object_test_util.h"
#include "slam/objects/object_mapper.h"
#include "slam/rig/rig_presets.h"
#include "slam/sequence/perception.h"
#include "slam/synthetic/drive.h"
#include "slam/synthetic/world.h"

namespace mcoo::objects::testing {

struct StreamOptions {
  int frames = 120;
  int keyframe_every = 2;
  double max_range_m = 30.0;
  double min_box_px = 12.0;
  double contour_noise_px = 0.5;
  double track_switch_rate = 0.02;   // a continued track gets a fresh id
  double identity_swap_rate = 0.01;  // two tracks of one camera exchange objects
  // Per image and pair of continued same-class tracks whose boxes overlap
  // by a quarter of the smaller one: they exchange their ids (a tracker at
  // an occlusion), as `mcoo synth`'s track_swap_rate.
  double overlap_swap_rate = 0.0;
  double label_confusion_rate = 0.05;
  double false_positive_rate = 0.2;  // per image
  uint64_t seed = 1;
};

struct StreamKeyframe {
  int64_t id = 0;
  int64_t timestamp_ns = 0;
  Rigid3d world_from_body;
  std::vector<CameraPerception> cameras;
  // Map points inside each detection, parallel to `cameras` (empty: none).
  PointsInDetections points;
};

struct Stream {
  Rig rig;
  std::vector<synthetic::WorldObject> objects;  // ground truth
  std::vector<StreamKeyframe> keyframes;
  int track_switches = 0;
  int identity_swaps = 0;
  int overlap_swaps = 0;
  int label_confusions = 0;
  int detections = 0;
};

inline Ellipsoid ToEllipsoid(const synthetic::WorldObject& object) {
  Ellipsoid e;
  e.center = object.center;
  e.semi_axes = object.semi_axes;
  e.rotation = object.rotation;
  return e;
}

inline Stream MakeStream(const StreamOptions& options) {
  Stream stream;
  const synthetic::SyntheticWorld world{synthetic::WorldOptions{}};
  synthetic::DriveOptions drive_options;
  drive_options.frames = options.frames;
  const synthetic::Drive drive(world.roads(), drive_options);
  RigPresetOptions preset;
  stream.rig = MakeRigPreset(preset);
  stream.objects = world.objects();
  std::vector<std::string> classes;
  for (const auto& o : world.objects()) classes.push_back(o.class_name);
  std::sort(classes.begin(), classes.end());
  classes.erase(std::unique(classes.begin(), classes.end()), classes.end());

  std::mt19937_64 rng(options.seed);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  std::normal_distribution<double> normal(0.0, 1.0);
  const size_t cameras = stream.rig.size();
  // Per camera: instance -> track id (while visible in consecutive frames).
  std::vector<std::map<int64_t, int64_t>> tracks(cameras);
  std::vector<std::set<int64_t>> visible_before(cameras);
  std::vector<int64_t> next_track(cameras, 1);

  for (int f = 0; f < options.frames; ++f) {
    const synthetic::DriveFrame& frame = drive.frames()[static_cast<size_t>(f)];
    const bool keyframe = f % options.keyframe_every == 0;
    StreamKeyframe out;
    out.id = f;
    out.timestamp_ns = frame.timestamp_ns;
    out.world_from_body = frame.world_from_body;
    std::map<int64_t, int64_t> view_groups;
    int64_t next_group = 0;
    for (size_t c = 0; c < cameras; ++c) {
      const RigCamera& rig_camera = stream.rig.camera(c);
      const CameraModel& model = *rig_camera.model;
      const Rigid3d world_from_cam = frame.world_from_body * rig_camera.body_from_cam;
      CameraPerception perception;
      perception.camera = rig_camera.name;
      perception.camera_index = static_cast<int>(c);
      std::set<int64_t> visible;
      for (const synthetic::WorldObject& object : world.objects()) {
        if ((object.center - world_from_cam.translation).norm() > options.max_range_m) continue;
        const auto outline = PixelOutline(ToEllipsoid(object), model, world_from_cam, 64);
        if (!outline) continue;
        int inside = 0;
        double x0 = 1e9, y0 = 1e9, x1 = -1e9, y1 = -1e9;
        for (const Eigen::Vector2d& p : *outline) {
          if (model.InImage(p)) ++inside;
        }
        if (inside < 0.7 * outline->size()) continue;
        Polygon2d contour;
        for (Eigen::Vector2d p : *outline) {
          p.x() =
              std::clamp(p.x() + options.contour_noise_px * normal(rng), -0.5, model.width() - 0.5);
          p.y() = std::clamp(p.y() + options.contour_noise_px * normal(rng), -0.5,
                             model.height() - 0.5);
          x0 = std::min(x0, p.x());
          y0 = std::min(y0, p.y());
          x1 = std::max(x1, p.x());
          y1 = std::max(y1, p.y());
          contour.push_back(p);
        }
        if (x1 - x0 < options.min_box_px || y1 - y0 < options.min_box_px) continue;
        visible.insert(object.id);
        // Tracks continue while visible in consecutive frames.
        if (visible_before[c].count(object.id) == 0 || tracks[c].count(object.id) == 0) {
          tracks[c][object.id] = next_track[c]++;
        } else if (uniform(rng) < options.track_switch_rate) {
          tracks[c][object.id] = next_track[c]++;
          if (keyframe) ++stream.track_switches;
        }
        Detection detection;
        detection.label = object.class_name;
        if (uniform(rng) < options.label_confusion_rate) {
          std::string other = detection.label;
          while (other == detection.label) {
            other = classes[static_cast<size_t>(uniform(rng) * classes.size()) % classes.size()];
          }
          detection.label = other;
          if (keyframe) ++stream.label_confusions;
        }
        detection.score = 0.6 + 0.35 * uniform(rng);
        detection.bbox = {x0, y0, x1, y1};
        detection.contour = std::move(contour);
        detection.gt = DetectionGroundTruth{object.id, object.class_name};
        perception.detections.push_back(std::move(detection));
      }
      // Identity swaps: two visible tracks exchange their objects from now on.
      std::vector<int64_t> ids(visible.begin(), visible.end());
      if (ids.size() >= 2 && uniform(rng) < options.identity_swap_rate * ids.size()) {
        const size_t a = static_cast<size_t>(uniform(rng) * ids.size()) % ids.size();
        size_t b = static_cast<size_t>(uniform(rng) * ids.size()) % ids.size();
        if (a == b) b = (b + 1) % ids.size();
        std::swap(tracks[c][ids[a]], tracks[c][ids[b]]);
        if (keyframe) ++stream.identity_swaps;
      }
      if (options.overlap_swap_rate > 0.0) {
        std::set<int64_t> swapped;
        const std::vector<Detection>& d = perception.detections;
        auto area = [](const std::array<double, 4>& b) { return (b[2] - b[0]) * (b[3] - b[1]); };
        for (size_t i = 0; i < d.size(); ++i) {
          for (size_t j = i + 1; j < d.size(); ++j) {
            const int64_t a = *d[i].gt->instance_id;
            const int64_t b = *d[j].gt->instance_id;
            if (d[i].gt->label != d[j].gt->label || visible_before[c].count(a) == 0 ||
                visible_before[c].count(b) == 0 || swapped.count(a) != 0 || swapped.count(b) != 0) {
              continue;
            }
            const double w =
                std::min(d[i].bbox[2], d[j].bbox[2]) - std::max(d[i].bbox[0], d[j].bbox[0]);
            const double h =
                std::min(d[i].bbox[3], d[j].bbox[3]) - std::max(d[i].bbox[1], d[j].bbox[1]);
            if (w <= 0.0 || h <= 0.0 || 4.0 * w * h < std::min(area(d[i].bbox), area(d[j].bbox))) {
              continue;
            }
            if (uniform(rng) >= options.overlap_swap_rate) continue;
            std::swap(tracks[c][a], tracks[c][b]);
            swapped.insert(a);
            swapped.insert(b);
            if (keyframe) ++stream.overlap_swaps;
          }
        }
      }
      for (Detection& detection : perception.detections) {
        const int64_t id = *detection.gt->instance_id;
        detection.track_id = tracks[c][id];
        const auto [it, inserted] = view_groups.emplace(id, next_group);
        if (inserted) ++next_group;
        detection.view_group = it->second;
      }
      // False positives: small random ellipses, fresh tracks, random labels.
      const int false_count = uniform(rng) < options.false_positive_rate ? 1 : 0;
      for (int k = 0; k < false_count; ++k) {
        Detection fp;
        fp.label = classes[static_cast<size_t>(uniform(rng) * classes.size()) % classes.size()];
        fp.score = 0.3 + 0.3 * uniform(rng);
        const double cx = 100 + uniform(rng) * (model.width() - 200);
        const double cy = 100 + uniform(rng) * (model.height() - 200);
        const double r = 10 + 30 * uniform(rng);
        for (int v = 0; v < 24; ++v) {
          const double t = 2.0 * 3.14159265358979323846 * v / 24;
          fp.contour.emplace_back(cx + r * std::cos(t), cy + 0.7 * r * std::sin(t));
        }
        fp.bbox = {cx - r, cy - 0.7 * r, cx + r, cy + 0.7 * r};
        fp.track_id = next_track[c]++;
        fp.view_group = next_group++;
        fp.gt = DetectionGroundTruth{std::nullopt, ""};
        perception.detections.push_back(std::move(fp));
      }
      visible_before[c] = visible;
      if (keyframe) stream.detections += static_cast<int>(perception.detections.size());
      out.cameras.push_back(std::move(perception));
    }
    if (keyframe) stream.keyframes.push_back(std::move(out));
  }
  return stream;
}

}  // namespace mcoo::objects::testing
