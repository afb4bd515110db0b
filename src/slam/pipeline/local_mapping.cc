#include "slam/pipeline/local_mapping.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <iterator>
#include <optional>
#include <set>

#include "slam/geometry/triangulation.h"
#include "slam/matching/hamming.h"
#include "slam/matching/projection_matching.h"
#include "slam/rig/rig_report.h"

namespace mcoo {
namespace {

constexpr double kDegToRad = M_PI / 180.0;

Rigid3d WorldFromCam(const SlamMap& map, const Keyframe& keyframe, int camera) {
  return keyframe.world_from_body * map.body_from_cam()[static_cast<size_t>(camera)];
}

// The keypoints of one view indexed by the angle of their direction about
// the baseline, so that each keypoint of the other view compares only those
// that can lie near its epipolar plane instead of all of them. A direction
// d at distance r = |d - (d.u)u| from the baseline axis u and angle theta
// about it lies within max_sine of the plane at angle phi exactly when
// r |sin(theta - phi)| <= max_sine; keypoints are kept in bands of r, and
// band [t, ...) is searched within asin(max_sine / t) of phi and of
// phi + pi (a superset: the exact test follows). Directions too close to
// the axis for any bound are always compared.
class EpipolarIndex {
 public:
  EpipolarIndex(const std::vector<Eigen::Vector3d>& directions, const std::vector<bool>& free,
                const Eigen::Vector3d& baseline, double max_sine) {
    axis_ = baseline.normalized();
    // Any unit vector not parallel to the axis spans the angle's origin.
    const Eigen::Vector3d helper =
        std::abs(axis_.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
    e1_ = axis_.cross(helper).normalized();
    e2_ = axis_.cross(e1_);
    static constexpr double kBandStarts[] = {0.02, 0.05, 0.1, 0.2, 0.4, 0.7};
    for (const double start : kBandStarts) {
      if (start <= max_sine) continue;  // no angular bound: compared always
      // A margin for rounding: the index must never miss a candidate.
      bands_.push_back({start, std::asin(max_sine / start) + 1e-6, {}});
    }
    for (size_t j = 0; j < directions.size(); ++j) {
      if (!free.empty() && !free[j]) continue;
      const Eigen::Vector3d& d = directions[j];
      const double x = d.dot(e1_);
      const double y = d.dot(e2_);
      const double r = std::hypot(x, y);
      Band* band = nullptr;
      for (Band& candidate : bands_) {
        if (r >= candidate.start) band = &candidate;
      }
      if (band == nullptr) {
        always_.push_back(static_cast<int>(j));
      } else {
        band->sorted.emplace_back(std::atan2(y, x), static_cast<int>(j));
      }
    }
    for (Band& band : bands_) std::sort(band.sorted.begin(), band.sorted.end());
  }

  // Indices, ascending, of the keypoints that may lie within max_sine of
  // the epipolar plane of `direction`.
  void Candidates(const Eigen::Vector3d& direction, std::vector<int>* out) const {
    out->assign(always_.begin(), always_.end());
    const double phi = std::atan2(direction.dot(e2_), direction.dot(e1_));
    for (const Band& band : bands_) {
      AppendWindow(band, phi, out);
      AppendWindow(band, phi + M_PI, out);
    }
    std::sort(out->begin(), out->end());
  }

 private:
  struct Band {
    double start;  // smallest distance from the axis in the band
    double alpha;  // angular half-window
    std::vector<std::pair<double, int>> sorted;  // (angle, index) by angle
  };

  // Entries of `band` within band.alpha of `centre`, wrapping around +-pi.
  static void AppendWindow(const Band& band, double centre, std::vector<int>* out) {
    double lo = centre - band.alpha;
    double hi = centre + band.alpha;
    // Bring lo into [-pi, pi).
    while (lo < -M_PI) {
      lo += 2.0 * M_PI;
      hi += 2.0 * M_PI;
    }
    while (lo >= M_PI) {
      lo -= 2.0 * M_PI;
      hi -= 2.0 * M_PI;
    }
    AppendRange(band.sorted, lo, std::min(hi, M_PI), out);
    if (hi > M_PI) AppendRange(band.sorted, -M_PI, hi - 2.0 * M_PI, out);
  }
  static void AppendRange(const std::vector<std::pair<double, int>>& sorted, double lo, double hi,
                          std::vector<int>* out) {
    auto it = std::lower_bound(sorted.begin(), sorted.end(), std::make_pair(lo, -1));
    for (; it != sorted.end() && it->first <= hi; ++it) out->push_back(it->second);
  }

  Eigen::Vector3d axis_;
  Eigen::Vector3d e1_;
  Eigen::Vector3d e2_;
  std::vector<int> always_;
  std::vector<Band> bands_;
};

}  // namespace

std::vector<FeatureMatch> MatchEpipolar(const CameraFeatures& a, const Rigid3d& world_from_cam_a,
                                        const std::vector<bool>& a_free,
                                        const CameraFeatures& b, const Rigid3d& world_from_cam_b,
                                        const std::vector<bool>& b_free, double max_epipolar_deg,
                                        const DescriptorMatchOptions& options,
                                        const std::vector<int32_t>& tags_a,
                                        const std::vector<int32_t>& tags_b) {
  std::vector<FeatureMatch> matches;
  const Eigen::Vector3d centre_a = world_from_cam_a.translation;
  const Eigen::Vector3d baseline = world_from_cam_b.translation - centre_a;
  if (baseline.norm() < 1e-9 || a.size() == 0 || b.size() == 0) return matches;
  const double max_sine = std::sin(max_epipolar_deg * kDegToRad);
  const bool tagged = tags_a.size() == a.size() && tags_b.size() == b.size();

  std::vector<Eigen::Vector3d> directions_b(b.size());
  for (size_t j = 0; j < b.size(); ++j) {
    directions_b[j] = world_from_cam_b.rotation * b.bearings[j];
  }
  // best_for_b[j]: (distance, index in a) of b's best partner so far.
  std::vector<std::pair<int, int>> best_for_b(b.size(), {std::numeric_limits<int>::max(), -1});
  const EpipolarIndex index(directions_b, b_free, baseline, max_sine);
  std::vector<int> nearby;
  std::vector<FeatureMatch> candidates;
  for (size_t i = 0; i < a.size(); ++i) {
    if (!a_free.empty() && !a_free[i]) continue;
    const Eigen::Vector3d direction_a = world_from_cam_a.rotation * a.bearings[i];
    Eigen::Vector3d normal = baseline.cross(direction_a);
    const double normal_norm = normal.norm();
    if (normal_norm < 1e-12) continue;
    normal /= normal_norm;
    const uint8_t* descriptor_a = a.descriptors.ptr<uint8_t>(static_cast<int>(i));
    // Object-aided: a keypoint on an object never matches one on another
    // object, and partners on the same object are ranked among themselves
    // first (similar texture elsewhere does not fail their ratio test).
    const int32_t tag = tagged ? tags_a[i] : kNoObjectKey;
    NearestTwo any;
    NearestTwo same;
    index.Candidates(direction_a, &nearby);
    for (const int candidate : nearby) {
      const auto j = static_cast<size_t>(candidate);
      const int32_t tag_b = tagged ? tags_b[j] : kNoObjectKey;
      if (tag != kNoObjectKey && tag_b != kNoObjectKey && tag_b != tag) continue;
      const Eigen::Vector3d& direction_b = directions_b[j];
      if (std::abs(normal.dot(direction_b)) > max_sine) continue;
      // The rays must meet in front of both cameras: solve
      // centre_a + s * da ~ centre_b + t * db for s, t > 0.
      const double d = direction_a.dot(direction_b);
      const double denominator = 1.0 - d * d;
      if (denominator < 1e-10) continue;
      const double e = direction_a.dot(baseline);
      const double f = direction_b.dot(baseline);
      const double s = (e - d * f) / denominator;
      const double t = (d * e - f) / denominator;
      if (s <= 0.0 || t <= 0.0) continue;
      const int distance =
          HammingDistance(descriptor_a, b.descriptors.ptr<uint8_t>(static_cast<int>(j)));
      any.Offer(static_cast<int>(j), distance);
      if (tag != kNoObjectKey && tag_b == tag) same.Offer(static_cast<int>(j), distance);
    }
    const NearestTwo& chosen = same.Passes(options) ? same : any;
    if (!chosen.Passes(options)) continue;
    const int best = chosen.best;
    const int best_index = chosen.index;
    std::pair<int, int>& slot = best_for_b[static_cast<size_t>(best_index)];
    if (best < slot.first) slot = {best, static_cast<int>(i)};
    candidates.push_back({static_cast<int>(i), best_index, best});
  }
  for (const FeatureMatch& candidate : candidates) {
    if (best_for_b[static_cast<size_t>(candidate.index_b)].second == candidate.index_a) {
      matches.push_back(candidate);
    }
  }
  return matches;
}

std::vector<std::pair<int, int>> OverlappingCameraPairs(const Rig& rig,
                                                        double min_overlap_fraction,
                                                        double max_axis_angle_deg) {
  std::vector<std::pair<int, int>> pairs;
  if (rig.size() < 2) return pairs;
  RigReportOptions options;
  options.sphere_samples = 4000;
  options.use_masks = false;
  const RigReport report = ComputeRigReport(rig, options);
  for (const CameraPairReport& pair : report.pairs) {
    if (pair.metric_triangulation && pair.overlap_fraction >= min_overlap_fraction &&
        pair.axis_angle_deg <= max_axis_angle_deg) {
      pairs.emplace_back(static_cast<int>(pair.first), static_cast<int>(pair.second));
    }
  }
  return pairs;
}

std::vector<bool> FreeKeypoints(const Keyframe& keyframe, int camera) {
  const std::vector<MapPointId>& ids = keyframe.point_ids[static_cast<size_t>(camera)];
  std::vector<bool> free(ids.size());
  for (size_t k = 0; k < ids.size(); ++k) free[k] = ids[k] == kNoMapPoint;
  return free;
}

std::vector<ViewPairTask> PlanTriangulation(const MappingOptions& options,
                                            const std::vector<std::pair<int, int>>& pairs,
                                            KeyframeId keyframe, bool within, bool across,
                                            const SlamMap& map, const ObjectTagger* tagger) {
  std::vector<ViewPairTask> tasks;
  const auto add = [&](KeyframeId keyframe_a, int camera_a, KeyframeId keyframe_b, int camera_b) {
    const Keyframe& a = map.keyframe(keyframe_a);
    const Keyframe& b = map.keyframe(keyframe_b);
    ViewPairTask task;
    task.a = {keyframe_a, camera_a, 0};
    task.b = {keyframe_b, camera_b, 0};
    task.features_a = &a.features.cameras[static_cast<size_t>(camera_a)];
    task.features_b = &b.features.cameras[static_cast<size_t>(camera_b)];
    if (task.features_a->size() == 0 || task.features_b->size() == 0) return;
    task.world_from_body_a = a.world_from_body;
    task.world_from_body_b = b.world_from_body;
    task.free_a = FreeKeypoints(a, camera_a);
    task.free_b = FreeKeypoints(b, camera_b);
    if (tagger != nullptr && !a.object_keys.empty() && !b.object_keys.empty()) {
      task.tags_a = tagger->Resolve(a.object_keys[static_cast<size_t>(camera_a)]);
      task.tags_b = tagger->Resolve(b.object_keys[static_cast<size_t>(camera_b)]);
    }
    tasks.push_back(std::move(task));
  };
  if (within) {
    for (const auto& [first, second] : pairs) add(keyframe, first, keyframe, second);
  }
  if (!across) return tasks;
  std::vector<KeyframeId> neighbours =
      map.LocalKeyframes(keyframe, static_cast<size_t>(options.triangulation_keyframes));
  // Early in a map (or after a weak stretch) the previous keyframe may share
  // few points; always include it.
  std::optional<KeyframeId> previous;
  auto it = map.keyframes().find(keyframe);
  if (it != map.keyframes().begin()) {
    previous = std::prev(it)->first;
    if (std::find(neighbours.begin(), neighbours.end(), *previous) == neighbours.end()) {
      neighbours.push_back(*previous);
    }
  }
  const int cameras = static_cast<int>(map.num_cameras());
  for (const KeyframeId neighbour : neighbours) {
    for (int camera = 0; camera < cameras; ++camera) add(keyframe, camera, neighbour, camera);
  }
  // Overlapping cameras see the same places from consecutive keyframes when
  // the rig turns (front now, left a moment later).
  if (previous) {
    for (const auto& [first, second] : pairs) {
      add(keyframe, first, *previous, second);
      add(keyframe, second, *previous, first);
    }
  }
  return tasks;
}

std::vector<PointCandidate> MatchAndTriangulate(const MappingOptions& options,
                                                const std::vector<Rigid3d>& body_from_cam,
                                                const std::vector<ViewPairTask>& tasks) {
  std::vector<PointCandidate> candidates;
  for (const ViewPairTask& task : tasks) {
    const Rigid3d& cam_a = body_from_cam[static_cast<size_t>(task.a.camera)];
    const Rigid3d& cam_b = body_from_cam[static_cast<size_t>(task.b.camera)];
    const std::vector<FeatureMatch> matches = MatchEpipolar(
        *task.features_a, task.world_from_body_a * cam_a, task.free_a, *task.features_b,
        task.world_from_body_b * cam_b, task.free_b, 2.0 * options.triangulation.max_error_deg,
        options.match, task.tags_a, task.tags_b);
    for (const FeatureMatch& match : matches) {
      std::vector<BearingRay> rays(2);
      rays[0].world_from_body = task.world_from_body_a;
      rays[0].body_from_cam = cam_a;
      rays[0].bearing_in_cam = task.features_a->bearings[static_cast<size_t>(match.index_a)];
      rays[1].world_from_body = task.world_from_body_b;
      rays[1].body_from_cam = cam_b;
      rays[1].bearing_in_cam = task.features_b->bearings[static_cast<size_t>(match.index_b)];
      const std::optional<TriangulatedPoint> point = TriangulateBearings(options.triangulation, rays);
      if (!point) continue;
      PointCandidate candidate;
      candidate.a = {task.a.keyframe, task.a.camera, match.index_a};
      candidate.b = {task.b.keyframe, task.b.camera, match.index_b};
      candidate.position_world = point->point_in_world;
      candidates.push_back(candidate);
    }
  }
  return candidates;
}

int AddTriangulatedPoints(const std::vector<PointCandidate>& candidates, SlamMap* map) {
  int created = 0;
  const auto is_free = [&](const PointObservation& observation) {
    if (!map->HasKeyframe(observation.keyframe)) return false;
    return map->keyframe(observation.keyframe)
               .point_ids[static_cast<size_t>(observation.camera)]
                         [static_cast<size_t>(observation.keypoint)] == kNoMapPoint;
  };
  for (const PointCandidate& candidate : candidates) {
    // An earlier candidate of this batch may have taken a keypoint.
    if (!is_free(candidate.a) || !is_free(candidate.b)) continue;
    const Keyframe& first = map->keyframe(candidate.a.keyframe);
    const cv::Mat descriptor = first.features.cameras[static_cast<size_t>(candidate.a.camera)]
                                   .descriptors.row(candidate.a.keypoint)
                                   .clone();
    const MapPointId id = map->AddPoint(candidate.position_world, descriptor, candidate.a.keyframe);
    map->AddObservation(id, candidate.a.keyframe, candidate.a.camera, candidate.a.keypoint);
    map->AddObservation(id, candidate.b.keyframe, candidate.b.camera, candidate.b.keypoint);
    map->UpdatePointNormal(id);
    ++created;
  }
  return created;
}

int TriangulateWithinKeyframe(const MappingOptions& options,
                              const std::vector<std::pair<int, int>>& pairs, KeyframeId keyframe,
                              SlamMap* map) {
  const std::vector<ViewPairTask> tasks =
      PlanTriangulation(options, pairs, keyframe, true, false, *map);
  return AddTriangulatedPoints(MatchAndTriangulate(options, map->body_from_cam(), tasks), map);
}

int TriangulateAcrossKeyframes(const MappingOptions& options,
                               const std::vector<std::pair<int, int>>& pairs, KeyframeId keyframe,
                               SlamMap* map) {
  const std::vector<ViewPairTask> tasks =
      PlanTriangulation(options, pairs, keyframe, false, true, *map);
  return AddTriangulatedPoints(MatchAndTriangulate(options, map->body_from_cam(), tasks), map);
}

int FuseNeighbourPoints(const MappingOptions& options, const Rig& rig, KeyframeId keyframe,
                        SlamMap* map) {
  if (options.fusion_radius_px <= 0.0) return 0;
  const Keyframe& current = map->keyframe(keyframe);
  std::set<MapPointId> own;
  for (const auto& ids : current.point_ids) {
    for (const MapPointId id : ids) {
      if (id != kNoMapPoint) own.insert(id);
    }
  }
  std::set<MapPointId> candidates;
  for (const KeyframeId neighbour :
       map->LocalKeyframes(keyframe, static_cast<size_t>(options.local_ba_keyframes))) {
    for (const auto& ids : map->keyframe(neighbour).point_ids) {
      for (const MapPointId id : ids) {
        if (id != kNoMapPoint && own.count(id) == 0) candidates.insert(id);
      }
    }
  }
  if (candidates.empty()) return 0;
  std::vector<ProjectionQuery> queries;
  std::vector<MapPointId> query_ids;
  queries.reserve(candidates.size());
  for (const MapPointId id : candidates) {
    const SlamPoint& point = map->point(id);
    queries.push_back({point.position_world, point.descriptor});
    query_ids.push_back(id);
  }
  ProjectionMatchOptions match;
  match.search_radius_px = options.fusion_radius_px;
  match.max_distance = options.match.max_distance;
  match.max_ratio = 1.0;
  const std::vector<ProjectionMatch> matches =
      MatchByProjection(match, rig, current.world_from_body, current.features, queries);
  int fused = 0;
  for (const ProjectionMatch& m : matches) {
    const MapPointId candidate = query_ids[static_cast<size_t>(m.query_index)];
    if (!map->HasPoint(candidate)) continue;  // merged away below
    const MapPointId existing = map->keyframe(keyframe)
                                    .point_ids[static_cast<size_t>(m.camera)]
                                    [static_cast<size_t>(m.keypoint)];
    // Check the geometry: the keypoint's bearing must agree with the point.
    const Keyframe& kf = map->keyframe(keyframe);
    const Rigid3d cam_from_world = WorldFromCam(*map, kf, m.camera).Inverse();
    const Eigen::Vector3d direction =
        (cam_from_world * map->point(candidate).position_world).normalized();
    const Eigen::Vector3d& bearing = kf.features.cameras[static_cast<size_t>(m.camera)]
                                         .bearings[static_cast<size_t>(m.keypoint)];
    if (direction.dot(bearing) < std::cos(2.0 * options.triangulation.max_error_deg * kDegToRad)) {
      continue;
    }
    if (existing == kNoMapPoint) {
      // A keyframe sees a point at most once per camera.
      bool seen_in_camera = false;
      for (const PointObservation& observation : map->point(candidate).observations) {
        seen_in_camera |= observation.keyframe == keyframe && observation.camera == m.camera;
      }
      if (seen_in_camera) continue;
      map->AddObservation(candidate, keyframe, m.camera, m.keypoint);
      ++fused;
    } else if (existing != candidate) {
      // Two points for one keypoint: keep the older, better observed one and
      // move the other's observations over where they do not clash.
      const MapPointId keep =
          map->point(existing).observations.size() >= map->point(candidate).observations.size()
              ? existing
              : candidate;
      const MapPointId drop = keep == existing ? candidate : existing;
      const std::vector<PointObservation> moved = map->point(drop).observations;
      map->RemovePoint(drop);
      for (const PointObservation& observation : moved) {
        const Keyframe& owner = map->keyframe(observation.keyframe);
        if (owner.point_ids[static_cast<size_t>(observation.camera)]
                           [static_cast<size_t>(observation.keypoint)] != kNoMapPoint) {
          continue;
        }
        bool clash = false;
        for (const PointObservation& other : map->point(keep).observations) {
          clash |= other.keyframe == observation.keyframe && other.camera == observation.camera;
        }
        if (!clash) {
          map->AddObservation(keep, observation.keyframe, observation.camera,
                              observation.keypoint);
        }
      }
      map->UpdatePointDescriptor(keep);
      map->UpdatePointNormal(keep);
      ++fused;
    }
  }
  return fused;
}

LocalBundle BuildLocalBundle(const SlamMap& map, KeyframeId keyframe, int window,
                             KeyframeId fixed_gauge) {
  LocalBundle bundle;
  bundle.data.body_from_cam = map.body_from_cam();
  std::vector<KeyframeId> optimized{keyframe};
  for (const KeyframeId id : map.LocalKeyframes(keyframe, static_cast<size_t>(window - 1))) {
    optimized.push_back(id);
  }
  std::map<KeyframeId, int> keyframe_index;
  const auto add_keyframe = [&](KeyframeId id, bool fixed) {
    auto [it, inserted] = keyframe_index.try_emplace(id, static_cast<int>(bundle.keyframes.size()));
    if (inserted) {
      bundle.keyframes.push_back(id);
      bundle.data.world_from_body.push_back(map.keyframe(id).world_from_body);
      bundle.data.fixed_keyframes.push_back(fixed);
    }
    return it->second;
  };
  for (const KeyframeId id : optimized) add_keyframe(id, id == fixed_gauge);

  std::map<MapPointId, int> point_index;
  for (const KeyframeId id : optimized) {
    for (const auto& ids : map.keyframe(id).point_ids) {
      for (const MapPointId point : ids) {
        if (point == kNoMapPoint || point_index.count(point) > 0) continue;
        point_index[point] = static_cast<int>(bundle.points.size());
        bundle.points.push_back(point);
        bundle.data.points_in_world.push_back(map.point(point).position_world);
      }
    }
  }
  for (size_t p = 0; p < bundle.points.size(); ++p) {
    for (const PointObservation& observation : map.point(bundle.points[p]).observations) {
      const int k = add_keyframe(observation.keyframe, true);
      BundleObservation entry;
      entry.keyframe = k;
      entry.camera = observation.camera;
      entry.point = static_cast<int>(p);
      entry.bearing_in_cam = map.keyframe(observation.keyframe)
                                 .features.cameras[static_cast<size_t>(observation.camera)]
                                 .bearings[static_cast<size_t>(observation.keypoint)];
      bundle.data.observations.push_back(entry);
      bundle.observations.push_back(observation);
    }
  }
  // With no fixed keyframe (the first window of a map) hold the oldest.
  if (std::none_of(bundle.data.fixed_keyframes.begin(), bundle.data.fixed_keyframes.end(),
                   [](bool fixed) { return fixed; })) {
    const auto oldest = std::min_element(bundle.keyframes.begin(), bundle.keyframes.end());
    bundle.data.fixed_keyframes[static_cast<size_t>(oldest - bundle.keyframes.begin())] = true;
  }
  return bundle;
}

int ApplyLocalBundle(const LocalBundle& bundle, const BundleAdjustmentSummary& summary,
                     SlamMap* map) {
  for (size_t k = 0; k < bundle.keyframes.size(); ++k) {
    if (bundle.data.fixed_keyframes[k] || !map->HasKeyframe(bundle.keyframes[k])) continue;
    map->SetKeyframePose(bundle.keyframes[k], bundle.data.world_from_body[k]);
  }
  for (size_t p = 0; p < bundle.points.size(); ++p) {
    if (map->HasPoint(bundle.points[p])) {
      map->SetPointPosition(bundle.points[p], bundle.data.points_in_world[p]);
    }
  }
  int removed = 0;
  std::set<MapPointId> touched;
  for (const int index : summary.outlier_observations) {
    const PointObservation& observation = bundle.observations[static_cast<size_t>(index)];
    const MapPointId point = bundle.points[static_cast<size_t>(
        bundle.data.observations[static_cast<size_t>(index)].point)];
    if (!map->HasPoint(point) || !map->HasKeyframe(observation.keyframe)) continue;
    const Keyframe& keyframe = map->keyframe(observation.keyframe);
    if (keyframe.point_ids[static_cast<size_t>(observation.camera)]
                          [static_cast<size_t>(observation.keypoint)] != point) {
      continue;
    }
    map->RemoveObservation(point, observation.keyframe, observation.camera, observation.keypoint);
    touched.insert(point);
    ++removed;
  }
  for (const MapPointId point : touched) {
    if (!map->HasPoint(point)) continue;
    if (map->point(point).observations.size() < 2) {
      map->RemovePoint(point);
    } else {
      map->UpdatePointNormal(point);
    }
  }
  return removed;
}


}  // namespace mcoo
