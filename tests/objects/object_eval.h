#pragma once

// Scoring of object maps against the synthetic ground truth, for the tests:
// pairwise association precision/recall/F1 over true detections, object
// precision/recall by majority instance, and ellipsoid accuracy.

#include <algorithm>
#include <cstdio>
#include <map>
#include <set>
#include <tuple>
#include <vector>

#include "objects/object_stream.h"
#include "slam/objects/object_mapper.h"

namespace mcoo::objects::testing {

struct Evaluation {
  double pair_precision = 0.0;
  double pair_recall = 0.0;
  double pair_f1 = 0.0;
  int objects = 0;        // final objects
  int false_objects = 0;  // majority is a false positive, or a duplicate
  int gt_seen = 0;        // instances detected in >= 3 keyframes
  int gt_found = 0;
  double object_precision = 0.0;
  double object_recall = 0.0;
  double median_centre_error_rel = 0.0;  // relative to the largest semi-axis
  double median_centre_error_m = 0.0;
  double median_axis_error_rel = 0.0;  // worst sorted axis, relative
  double median_iou = 0.0;
  int within_tolerance = 0;  // matched objects with centre < 5% size, axes within 15%
  int matched = 0;
};

inline double Median(std::vector<double> values) {
  if (values.empty()) return 0.0;
  std::sort(values.begin(), values.end());
  return values[values.size() / 2];
}

inline Eigen::Vector3d Sorted(const Eigen::Vector3d& v) {
  Eigen::Vector3d s = v;
  std::sort(s.data(), s.data() + 3);
  return s;
}

inline ObjectMapper RunMapper(const Stream& stream, const ObjectMapperOptions& options) {
  ObjectMapper mapper(options);
  for (const StreamKeyframe& kf : stream.keyframes) {
    mapper.AddKeyframe(kf.id, kf.timestamp_ns, kf.world_from_body, stream.rig, kf.cameras);
  }
  mapper.Optimize();
  mapper.Prune(true);
  return mapper;
}

inline Evaluation Evaluate(const Stream& stream, const ObjectMapper& mapper) {
  // Ground truth of every detection, by (keyframe, camera, detection).
  std::map<std::tuple<int64_t, int, int>, int64_t> truth;
  std::map<int64_t, std::set<int64_t>> keyframes_of_instance;
  std::map<int64_t, int64_t> detections_of_instance;
  for (const auto& kf : stream.keyframes) {
    for (const CameraPerception& camera : kf.cameras) {
      for (size_t k = 0; k < camera.detections.size(); ++k) {
        const auto& gt = camera.detections[k].gt;
        const int64_t id = gt && gt->instance_id ? *gt->instance_id : -1;
        truth[{kf.id, camera.camera_index, static_cast<int>(k)}] = id;
        if (id >= 0) {
          keyframes_of_instance[id].insert(kf.id);
          ++detections_of_instance[id];
        }
      }
    }
  }
  Evaluation ev;
  // Pairwise counts over true detections.
  auto pairs = [](int64_t n) { return static_cast<double>(n) * (n - 1) / 2.0; };
  double same_object = 0.0, same_both = 0.0, same_truth = 0.0;
  for (const auto& [id, n] : detections_of_instance) same_truth += pairs(n);
  std::map<int64_t, ObjectId> claimed;  // instance -> object
  std::vector<double> centre_rel, centre_m, axis_rel, ious;
  for (const auto& [id, object] : mapper.objects()) {
    std::map<int64_t, int64_t> counts;
    int64_t true_count = 0;
    for (const ObjectObservation& o : object.observations) {
      const int64_t gt = truth.at({o.keyframe_id, o.camera, o.detection});
      if (gt < 0) continue;
      ++counts[gt];
      ++true_count;
    }
    same_object += pairs(true_count);
    int64_t majority = -1, best = 0;
    for (const auto& [gt, n] : counts) {
      same_both += pairs(n);
      if (n > best) {
        best = n;
        majority = gt;
      }
    }
    ++ev.objects;
    if (majority < 0 || 2 * best < object.observation_count() || claimed.count(majority) != 0) {
      ++ev.false_objects;
      continue;
    }
    claimed[majority] = id;
    const synthetic::WorldObject& gt_object = stream.objects[static_cast<size_t>(majority - 1)];
    const double size = gt_object.semi_axes.maxCoeff();
    const double centre_error = (object.ellipsoid.center - gt_object.center).norm();
    const double axis_error = (Sorted(object.ellipsoid.semi_axes) - Sorted(gt_object.semi_axes))
                                  .cwiseQuotient(Sorted(gt_object.semi_axes))
                                  .cwiseAbs()
                                  .maxCoeff();
    centre_m.push_back(centre_error);
    centre_rel.push_back(centre_error / size);
    axis_rel.push_back(axis_error);
    ious.push_back(EllipsoidIoU(object.ellipsoid, ToEllipsoid(gt_object), 4000));
    ++ev.matched;
    if (centre_error < 0.05 * size && axis_error < 0.15) ++ev.within_tolerance;
  }
  for (const auto& [id, keyframes] : keyframes_of_instance) {
    if (keyframes.size() < 3) continue;
    ++ev.gt_seen;
    if (claimed.count(id) != 0) ++ev.gt_found;
  }
  ev.pair_precision = same_object > 0 ? same_both / same_object : 0.0;
  ev.pair_recall = same_truth > 0 ? same_both / same_truth : 0.0;
  ev.pair_f1 = ev.pair_precision + ev.pair_recall > 0
                   ? 2 * ev.pair_precision * ev.pair_recall / (ev.pair_precision + ev.pair_recall)
                   : 0.0;
  ev.object_precision =
      ev.objects > 0 ? 1.0 - static_cast<double>(ev.false_objects) / ev.objects : 0.0;
  ev.object_recall = ev.gt_seen > 0 ? static_cast<double>(ev.gt_found) / ev.gt_seen : 0.0;
  ev.median_centre_error_rel = Median(centre_rel);
  ev.median_centre_error_m = Median(centre_m);
  ev.median_axis_error_rel = Median(axis_rel);
  ev.median_iou = Median(ious);
  return ev;
}

inline void Print(const char* name, const Evaluation& ev) {
  std::printf(
      "%-12s pairF1 %.4f (P %.4f R %.4f) objects %d false %d | GT seen %d found %d | "
      "objP %.3f objR %.3f | centre med %.3f m (%.3f rel) axes med %.3f IoU med %.3f | "
      "in tolerance %d/%d\n",
      name, ev.pair_f1, ev.pair_precision, ev.pair_recall, ev.objects, ev.false_objects, ev.gt_seen,
      ev.gt_found, ev.object_precision, ev.object_recall, ev.median_centre_error_m,
      ev.median_centre_error_rel, ev.median_axis_error_rel, ev.median_iou, ev.within_tolerance,
      ev.matched);
}

}  // namespace mcoo::objects::testing
