#pragma once

// Scoring of object maps against the synthetic ground truth, for the tests:
// pairwise association precision/recall/F1 over true detections, object
// precision/recall by majority instance, and ellipsoid accuracy.

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <functional>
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

// `setup` (optional) prepares the mapper before the first keyframe.
inline ObjectMapper RunMapper(const Stream& stream, const ObjectMapperOptions& options,
                              const std::function<void(ObjectMapper*)>& setup = nullptr) {
  ObjectMapper mapper(options);
  if (setup) setup(&mapper);
  for (const StreamKeyframe& kf : stream.keyframes) {
    mapper.AddKeyframe(kf.id, kf.timestamp_ns, kf.world_from_body, stream.rig, kf.cameras,
                       kf.points.empty() ? nullptr : &kf.points);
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

// Why ground-truth objects are missed, split or badly placed: per instance
// seen in >= 3 keyframes, the fate of its detections (no observation, in no
// final object, in objects it does not dominate), how many final objects
// share them, how truncated they are, how well each observation's ellipse
// matches the ground-truth ellipsoid's projection on the same plane, and
// the centre error; summed up by cause and by class. Printed, for the
// record of the tests and the benchmark.
inline void PrintDiagnostics(const Stream& stream, const ObjectMapper& mapper,
                             bool per_object = false) {
  struct Fate {
    int detections = 0;
    int observations = 0;  // became an observation (in some final object)
    int truncated = 0;
    int border = 0;  // box touches the image border
    std::map<ObjectId, int> objects;
    std::vector<double> fit_iou;  // observation ellipse vs projected ground truth
    std::set<int64_t> keyframes;
  };
  std::map<int64_t, Fate> fates;
  struct ObservationQuality {
    int detections = 0, made = 0, truncated = 0;
    std::vector<double> iou, offset, scale;
  };
  std::map<std::string, ObservationQuality> observation_quality;
  std::map<std::tuple<int64_t, int, int>, int64_t> truth;
  for (const auto& kf : stream.keyframes) {
    for (const CameraPerception& camera : kf.cameras) {
      const CameraModel& model = *stream.rig.camera(static_cast<size_t>(camera.camera_index)).model;
      for (size_t k = 0; k < camera.detections.size(); ++k) {
        const Detection& d = camera.detections[k];
        const int64_t id = d.gt && d.gt->instance_id ? *d.gt->instance_id : -1;
        truth[{kf.id, camera.camera_index, static_cast<int>(k)}] = id;
        if (id < 0) continue;
        Fate& fate = fates[id];
        ++fate.detections;
        fate.keyframes.insert(kf.id);
        if (d.bbox[0] < 1.0 || d.bbox[1] < 1.0 || d.bbox[2] > model.width() - 2.0 ||
            d.bbox[3] > model.height() - 2.0) {
          ++fate.border;
        }
        const RigCamera& rig_camera = stream.rig.camera(static_cast<size_t>(camera.camera_index));
        const std::optional<ObjectObservation> o = MakeObservation(
            d, model, kf.world_from_body, rig_camera.body_from_cam, mapper.options().observation);
        const std::string& name = stream.objects[static_cast<size_t>(id - 1)].class_name;
        ObservationQuality& quality = observation_quality[name];
        ++quality.detections;
        if (!o) continue;
        ++quality.made;
        if (o->truncated) ++quality.truncated;
        const std::optional<Ellipse2d> projected =
            ProjectEllipsoid(ToEllipsoid(stream.objects[static_cast<size_t>(id - 1)]), o->plane);
        if (!projected) continue;
        quality.iou.push_back(EllipseIoU(*projected, o->ellipse));
        quality.offset.push_back((projected->center - o->ellipse.center).norm() /
                                 std::sqrt(projected->semi_axes.prod()));
        quality.scale.push_back(
            std::sqrt(o->ellipse.semi_axes.prod() / projected->semi_axes.prod()));
      }
    }
  }
  std::map<ObjectId, int64_t> majority_of;
  for (const auto& [id, object] : mapper.objects()) {
    std::map<int64_t, int> counts;
    for (const ObjectObservation& o : object.observations) {
      const int64_t gt = truth.at({o.keyframe_id, o.camera, o.detection});
      ++counts[gt];
      if (gt < 0) continue;
      Fate& fate = fates[gt];
      ++fate.observations;
      if (o.truncated) ++fate.truncated;
      ++fate.objects[id];
      const std::optional<Ellipse2d> projected =
          ProjectEllipsoid(ToEllipsoid(stream.objects[static_cast<size_t>(gt - 1)]), o.plane);
      fate.fit_iou.push_back(projected ? EllipseIoU(*projected, o.ellipse) : 0.0);
    }
    int best = 0;
    int64_t majority = -1;
    for (const auto& [gt, n] : counts) {
      if (n > best) {
        best = n;
        majority = gt;
      }
    }
    majority_of[id] = 2 * best >= object.observation_count() ? majority : -1;
  }
  std::map<std::string, int> causes;
  std::map<std::string, std::pair<int, int>> by_class;  // found, seen
  std::map<std::string, std::vector<double>> errors_by_class;
  std::vector<double> all_fit;
  for (const auto& [id, fate] : fates) {
    if (fate.keyframes.size() < 3) continue;
    const synthetic::WorldObject& gt = stream.objects[static_cast<size_t>(id - 1)];
    auto& cls = by_class[gt.class_name];
    ++cls.second;
    ObjectId own = kNoObject;
    int own_count = 0;
    for (const auto& [object, n] : fate.objects) {
      if (majority_of[object] == id && n > own_count) {
        own = object;
        own_count = n;
      }
    }
    std::string cause;
    double error = -1.0;
    if (own != kNoObject) {
      ++cls.first;
      error = (mapper.objects().at(own).ellipsoid.center - gt.center).norm();
      errors_by_class[gt.class_name].push_back(error);
      cause = error > 0.3 ? "found, centre > 0.3 m" : "found";
      if (per_object) {
        // Refined from the truth: the error the cost function itself leaves.
        const ObjectLandmark& landmark = mapper.objects().at(own);
        std::vector<const ObjectObservation*> usable;
        for (const ObjectObservation& o : landmark.observations) usable.push_back(&o);
        Ellipsoid from_truth = ToEllipsoid(gt);
        RefineEllipsoid(usable, landmark.PointCentroid(), mapper.options().refine, &from_truth);
        if (const char* env = std::getenv("MCOO_DIAG_GT"); env && std::atoll(env) == id) {
          for (const ObjectObservation& o : landmark.observations) {
            const auto g = ProjectEllipsoid(ToEllipsoid(gt), o.plane);
            const auto e = ProjectEllipsoid(landmark.ellipsoid, o.plane);
            std::printf(
                "    kf %3lld cam %d tr %d obs c(%.3f %.3f) ax(%.3f %.3f %.2f) | gt c(%.3f %.3f) "
                "ax(%.3f %.3f %.2f) | est c(%.3f %.3f) ax(%.3f %.3f)\n",
                static_cast<long long>(o.keyframe_id), o.camera, o.truncated ? 1 : 0,
                o.ellipse.center.x(), o.ellipse.center.y(), o.ellipse.semi_axes.x(),
                o.ellipse.semi_axes.y(), o.ellipse.angle, g ? g->center.x() : 0,
                g ? g->center.y() : 0, g ? g->semi_axes.x() : 0, g ? g->semi_axes.y() : 0,
                g ? g->angle : 0, e ? e->center.x() : 0, e ? e->center.y() : 0,
                e ? e->semi_axes.x() : 0, e ? e->semi_axes.y() : 0);
          }
        }
        std::printf(
            "  gt %3lld refined from the truth: centre error %.2f m, IoU %.2f; estimate IoU %.2f\n",
            static_cast<long long>(id), (from_truth.center - gt.center).norm(),
            EllipsoidIoU(from_truth, ToEllipsoid(gt), 4000),
            EllipsoidIoU(landmark.ellipsoid, ToEllipsoid(gt), 4000));
      }
      if (fate.objects.size() > 1) cause += ", split";
    } else if (fate.observations == 0) {
      cause = "missed: no detection in a final object";
    } else {
      cause = "missed: detections only in objects of other instances";
    }
    ++causes[cause];
    const double fit = Median(fate.fit_iou);
    all_fit.insert(all_fit.end(), fate.fit_iou.begin(), fate.fit_iou.end());
    if (per_object) {
      std::printf(
          "  gt %3lld %-13s det %3d kf %2zu obs %3d trunc %3d border %3d objects %zu fitIoU %.2f "
          "err %.2f | %s\n",
          static_cast<long long>(id), gt.class_name.c_str(), fate.detections, fate.keyframes.size(),
          fate.observations, fate.truncated, fate.border, fate.objects.size(), fit, error,
          cause.c_str());
    }
  }
  std::printf("  causes:");
  for (const auto& [cause, n] : causes) std::printf(" [%s: %d]", cause.c_str(), n);
  std::printf("\n  by class (found/seen, median centre error):");
  for (const auto& [name, counts] : by_class) {
    std::printf(" %s %d/%d %.2f;", name.c_str(), counts.first, counts.second,
                Median(errors_by_class[name]));
  }
  std::printf("\n  median observation-vs-truth ellipse IoU %.3f (in final objects)\n",
              Median(all_fit));
  std::printf(
      "  observations by class (made/detections, truncated, median IoU with the projected truth, "
      "centre offset / size, scale):\n");
  for (const auto& [name, q] : observation_quality) {
    std::printf("    %-13s %4d/%4d trunc %3d IoU %.2f offset %.2f scale %.2f\n", name.c_str(),
                q.made, q.detections, q.truncated, Median(q.iou), Median(q.offset),
                Median(q.scale));
  }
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
