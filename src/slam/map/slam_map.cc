#include "slam/map/slam_map.h"

#include <algorithm>
#include <set>
#include <string>
#include <tuple>

#include "graph/util/error.h"
#include "slam/matching/hamming.h"

namespace mcoo {
namespace {

std::string KeyframeName(KeyframeId id) { return "keyframe " + std::to_string(id); }
std::string PointName(MapPointId id) { return "map point " + std::to_string(id); }

}  // namespace

void MapPointCullingOptions::Check() const {
  if (!(min_found_ratio >= 0.0 && min_found_ratio <= 1.0)) {
    ThrowInputError("min_found_ratio", "must be in [0, 1]");
  }
  if (min_keyframes_since_creation < 0) {
    ThrowInputError("min_keyframes_since_creation", "must be non-negative");
  }
  if (min_observing_keyframes < 0) {
    ThrowInputError("min_observing_keyframes", "must be non-negative");
  }
}

SlamMap::SlamMap(std::vector<Rigid3d> body_from_cam) : body_from_cam_(std::move(body_from_cam)) {
  if (body_from_cam_.empty()) ThrowInputError("slam map", "the rig has no cameras");
}

const Keyframe& SlamMap::keyframe(KeyframeId id) const {
  const auto it = keyframes_.find(id);
  if (it == keyframes_.end()) ThrowInputError(KeyframeName(id), "not in the map");
  return it->second;
}

void SlamMap::SetObjectKeys(KeyframeId id, std::vector<std::vector<int32_t>> keys) {
  const auto it = keyframes_.find(id);
  if (it == keyframes_.end()) ThrowInputError(KeyframeName(id), "not in the map");
  const MultiFrameFeatures& features = it->second.features;
  bool fits = keys.size() == features.num_cameras();
  for (size_t c = 0; fits && c < keys.size(); ++c) {
    fits = keys[c].size() == features.cameras[c].size();
  }
  if (!fits) ThrowInputError(KeyframeName(id), "object keys do not match its keypoints");
  it->second.object_keys = std::move(keys);
}

const SlamPoint& SlamMap::point(MapPointId id) const {
  const auto it = points_.find(id);
  if (it == points_.end()) ThrowInputError(PointName(id), "not in the map");
  return it->second;
}

Keyframe& SlamMap::MutableKeyframe(KeyframeId id) {
  return const_cast<Keyframe&>(static_cast<const SlamMap&>(*this).keyframe(id));
}

SlamPoint& SlamMap::MutablePoint(MapPointId id) {
  return const_cast<SlamPoint&>(static_cast<const SlamMap&>(*this).point(id));
}

KeyframeId SlamMap::AddKeyframe(int64_t timestamp_ns, const Rigid3d& world_from_body,
                                MultiFrameFeatures features) {
  if (features.num_cameras() != num_cameras()) {
    ThrowInputError("keyframe features", "has " + std::to_string(features.num_cameras()) +
                                             " cameras, the rig " + std::to_string(num_cameras()));
  }
  for (const CameraFeatures& camera : features.cameras) {
    CheckOrbDescriptors(camera.descriptors, static_cast<int>(camera.size()), "keyframe features");
    if (camera.bearings.size() != camera.size()) {
      ThrowInputError("keyframe features", "needs one bearing per keypoint");
    }
  }
  Keyframe keyframe;
  keyframe.id = next_keyframe_id_++;
  keyframe.timestamp_ns = timestamp_ns;
  keyframe.world_from_body = world_from_body;
  keyframe.point_ids.reserve(features.num_cameras());
  for (const CameraFeatures& camera : features.cameras) {
    keyframe.point_ids.emplace_back(camera.size(), kNoMapPoint);
  }
  keyframe.features = std::move(features);
  const KeyframeId id = keyframe.id;
  keyframes_.emplace(id, std::move(keyframe));
  return id;
}

std::vector<MapPointId> SlamMap::RemoveKeyframe(KeyframeId id) {
  const Keyframe& keyframe = this->keyframe(id);
  std::vector<PointObservation> observations;
  std::vector<MapPointId> observed;
  for (size_t camera = 0; camera < keyframe.point_ids.size(); ++camera) {
    for (size_t keypoint = 0; keypoint < keyframe.point_ids[camera].size(); ++keypoint) {
      const MapPointId point = keyframe.point_ids[camera][keypoint];
      if (point == kNoMapPoint) continue;
      observations.push_back({id, static_cast<int>(camera), static_cast<int>(keypoint)});
      observed.push_back(point);
    }
  }
  for (size_t i = 0; i < observations.size(); ++i) {
    RemoveObservation(observed[i], id, observations[i].camera, observations[i].keypoint);
  }
  std::sort(observed.begin(), observed.end());
  observed.erase(std::unique(observed.begin(), observed.end()), observed.end());
  std::vector<MapPointId> removed;
  for (MapPointId point : observed) {
    if (points_.at(point).observations.empty()) {
      points_.erase(point);
      removed.push_back(point);
    }
  }
  covisibility_.erase(id);
  keyframes_.erase(id);
  return removed;
}

void SlamMap::SetKeyframePose(KeyframeId id, const Rigid3d& world_from_body) {
  MutableKeyframe(id).world_from_body = world_from_body;
}

MapPointId SlamMap::AddPoint(const Eigen::Vector3d& position_world, const cv::Mat& descriptor,
                             KeyframeId first_keyframe) {
  CheckOrbDescriptors(descriptor, 1, "map point descriptor");
  if (!position_world.allFinite()) ThrowInputError("map point position", "must be finite");
  SlamPoint point;
  point.id = next_point_id_++;
  point.position_world = position_world;
  point.descriptor = descriptor.clone();
  point.first_keyframe = first_keyframe;
  const MapPointId id = point.id;
  points_.emplace(id, std::move(point));
  return id;
}

void SlamMap::RemovePoint(MapPointId id) {
  const std::vector<PointObservation> observations = point(id).observations;
  for (const PointObservation& observation : observations) {
    RemoveObservation(id, observation.keyframe, observation.camera, observation.keypoint);
  }
  points_.erase(id);
}

void SlamMap::SetPointPosition(MapPointId id, const Eigen::Vector3d& position_world) {
  if (!position_world.allFinite()) ThrowInputError("map point position", "must be finite");
  MutablePoint(id).position_world = position_world;
}

int SlamMap::CountObservationsBy(const SlamPoint& point, KeyframeId keyframe) {
  return static_cast<int>(std::count_if(point.observations.begin(), point.observations.end(),
                                        [keyframe](const PointObservation& observation) {
                                          return observation.keyframe == keyframe;
                                        }));
}

void SlamMap::AddWeight(KeyframeId a, KeyframeId b, int delta) {
  for (const auto& [from, to] : {std::make_pair(a, b), std::make_pair(b, a)}) {
    std::map<KeyframeId, int>& edges = covisibility_[from];
    const int weight = (edges[to] += delta);
    if (weight == 0) edges.erase(to);
    if (edges.empty()) covisibility_.erase(from);
  }
}

void SlamMap::UpdateCovisibility(const SlamPoint& point, KeyframeId keyframe, int delta) {
  std::set<KeyframeId> others;
  for (const PointObservation& observation : point.observations) {
    if (observation.keyframe != keyframe) others.insert(observation.keyframe);
  }
  for (KeyframeId other : others) AddWeight(keyframe, other, delta);
}

void SlamMap::AddObservation(MapPointId point_id, KeyframeId keyframe_id, int camera,
                             int keypoint) {
  SlamPoint& point = MutablePoint(point_id);
  Keyframe& keyframe = MutableKeyframe(keyframe_id);
  if (camera < 0 || static_cast<size_t>(camera) >= keyframe.point_ids.size()) {
    ThrowInputError(KeyframeName(keyframe_id), "has no camera " + std::to_string(camera));
  }
  std::vector<MapPointId>& slots = keyframe.point_ids[static_cast<size_t>(camera)];
  if (keypoint < 0 || static_cast<size_t>(keypoint) >= slots.size()) {
    ThrowInputError(KeyframeName(keyframe_id), "camera " + std::to_string(camera) +
                                                   " has no keypoint " + std::to_string(keypoint));
  }
  MapPointId& slot = slots[static_cast<size_t>(keypoint)];
  if (slot != kNoMapPoint) {
    ThrowInputError(KeyframeName(keyframe_id), "keypoint " + std::to_string(keypoint) +
                                                   " of camera " + std::to_string(camera) +
                                                   " already observes " + PointName(slot));
  }
  if (CountObservationsBy(point, keyframe_id) == 0) UpdateCovisibility(point, keyframe_id, +1);
  slot = point_id;
  point.observations.push_back({keyframe_id, camera, keypoint});
}

void SlamMap::RemoveObservation(MapPointId point_id, KeyframeId keyframe_id, int camera,
                                int keypoint) {
  SlamPoint& point = MutablePoint(point_id);
  Keyframe& keyframe = MutableKeyframe(keyframe_id);
  const PointObservation observation{keyframe_id, camera, keypoint};
  const auto it = std::find(point.observations.begin(), point.observations.end(), observation);
  if (it == point.observations.end()) {
    ThrowInputError(PointName(point_id), "is not observed by keypoint " + std::to_string(keypoint) +
                                             " of camera " + std::to_string(camera) + " in " +
                                             KeyframeName(keyframe_id));
  }
  point.observations.erase(it);
  keyframe.point_ids[static_cast<size_t>(camera)][static_cast<size_t>(keypoint)] = kNoMapPoint;
  if (CountObservationsBy(point, keyframe_id) == 0) UpdateCovisibility(point, keyframe_id, -1);
}

int SlamMap::NumObservingKeyframes(MapPointId id) const {
  std::set<KeyframeId> observing;
  for (const PointObservation& observation : point(id).observations) {
    observing.insert(observation.keyframe);
  }
  return static_cast<int>(observing.size());
}

void SlamMap::UpdatePointDescriptor(MapPointId id) {
  SlamPoint& point = MutablePoint(id);
  std::vector<const uint8_t*> descriptors;
  descriptors.reserve(point.observations.size());
  for (const PointObservation& observation : point.observations) {
    const Keyframe& keyframe = keyframes_.at(observation.keyframe);
    descriptors.push_back(
        keyframe.features.cameras[static_cast<size_t>(observation.camera)].descriptors.ptr<uint8_t>(
            observation.keypoint));
  }
  const int best = MedianBestDescriptorIndex(descriptors);
  if (best < 0) return;
  const PointObservation& chosen = point.observations[static_cast<size_t>(best)];
  point.descriptor = keyframes_.at(chosen.keyframe)
                         .features.cameras[static_cast<size_t>(chosen.camera)]
                         .descriptors.row(chosen.keypoint)
                         .clone();
}

void SlamMap::UpdatePointNormal(MapPointId id) {
  SlamPoint& point = MutablePoint(id);
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  for (const PointObservation& observation : point.observations) {
    const Keyframe& keyframe = keyframes_.at(observation.keyframe);
    const Eigen::Vector3d centre_world =
        keyframe.world_from_body *
        body_from_cam_[static_cast<size_t>(observation.camera)].translation;
    const Eigen::Vector3d direction = point.position_world - centre_world;
    const double length = direction.norm();
    if (length > 0.0) sum += direction / length;
  }
  const double length = sum.norm();
  point.normal_world = length > 0.0 ? Eigen::Vector3d(sum / length) : Eigen::Vector3d::Zero();
}

void SlamMap::IncreaseVisible(MapPointId id, int count) { MutablePoint(id).visible += count; }

void SlamMap::IncreaseFound(MapPointId id, int count) { MutablePoint(id).found += count; }

int SlamMap::CovisibilityWeight(KeyframeId a, KeyframeId b) const {
  const auto it = covisibility_.find(a);
  if (it == covisibility_.end()) return 0;
  const auto edge = it->second.find(b);
  return edge == it->second.end() ? 0 : edge->second;
}

std::vector<std::pair<KeyframeId, int>> SlamMap::Covisible(KeyframeId id, int min_weight) const {
  keyframe(id);
  std::vector<std::pair<KeyframeId, int>> covisible;
  const auto it = covisibility_.find(id);
  if (it == covisibility_.end()) return covisible;
  for (const auto& [other, weight] : it->second) {
    if (weight >= min_weight) covisible.emplace_back(other, weight);
  }
  std::sort(covisible.begin(), covisible.end(),
            [](const std::pair<KeyframeId, int>& lhs, const std::pair<KeyframeId, int>& rhs) {
              return std::make_tuple(-lhs.second, lhs.first) <
                     std::make_tuple(-rhs.second, rhs.first);
            });
  return covisible;
}

std::vector<KeyframeId> SlamMap::LocalKeyframes(KeyframeId id, size_t count) const {
  std::vector<KeyframeId> local;
  for (const auto& [other, weight] : Covisible(id, 1)) {
    if (local.size() >= count) break;
    local.push_back(other);
  }
  return local;
}

std::vector<MapPointId> SlamMap::PointsToCull(const MapPointCullingOptions& options,
                                              KeyframeId current_keyframe) const {
  options.Check();
  std::vector<MapPointId> cull;
  for (const auto& [id, point] : points_) {
    if (current_keyframe < point.first_keyframe ||
        current_keyframe - point.first_keyframe <
            static_cast<KeyframeId>(options.min_keyframes_since_creation)) {
      continue;
    }
    if (point.FoundRatio() < options.min_found_ratio ||
        NumObservingKeyframes(id) < options.min_observing_keyframes) {
      cull.push_back(id);
    }
  }
  return cull;
}

std::vector<MapPointId> SlamMap::CullPoints(const MapPointCullingOptions& options,
                                            KeyframeId current_keyframe) {
  std::vector<MapPointId> cull = PointsToCull(options, current_keyframe);
  for (MapPointId id : cull) RemovePoint(id);
  return cull;
}

std::vector<std::string> SlamMap::CheckInvariants() const {
  std::vector<std::string> problems;
  std::map<std::pair<KeyframeId, KeyframeId>, int> recount;
  for (const auto& [id, point] : points_) {
    if (point.id != id) problems.push_back(PointName(id) + ": stored under another id");
    if (id >= next_point_id_) problems.push_back(PointName(id) + ": id not yet assigned");
    if (point.descriptor.rows != 1 || point.descriptor.cols != kOrbDescriptorBytes ||
        point.descriptor.type() != CV_8U) {
      problems.push_back(PointName(id) + ": descriptor is not 1x32 CV_8U");
    }
    std::set<KeyframeId> observing;
    for (size_t i = 0; i < point.observations.size(); ++i) {
      const PointObservation& observation = point.observations[i];
      const std::string where =
          PointName(id) + ": observation in " + KeyframeName(observation.keyframe) + " camera " +
          std::to_string(observation.camera) + " keypoint " + std::to_string(observation.keypoint);
      if (std::find(point.observations.begin(), point.observations.begin() + i, observation) !=
          point.observations.begin() + i) {
        problems.push_back(where + " repeats");
      }
      const auto keyframe = keyframes_.find(observation.keyframe);
      if (keyframe == keyframes_.end()) {
        problems.push_back(where + ": keyframe missing");
        continue;
      }
      const auto& slots = keyframe->second.point_ids;
      if (observation.camera < 0 || static_cast<size_t>(observation.camera) >= slots.size() ||
          observation.keypoint < 0 ||
          static_cast<size_t>(observation.keypoint) >=
              slots[static_cast<size_t>(observation.camera)].size()) {
        problems.push_back(where + ": out of range");
        continue;
      }
      if (slots[static_cast<size_t>(observation.camera)]
               [static_cast<size_t>(observation.keypoint)] != id) {
        problems.push_back(where + ": keyframe slot holds another point");
      }
      observing.insert(observation.keyframe);
    }
    for (auto a = observing.begin(); a != observing.end(); ++a) {
      for (auto b = std::next(a); b != observing.end(); ++b) ++recount[{*a, *b}];
    }
  }
  for (const auto& [id, keyframe] : keyframes_) {
    if (keyframe.id != id) problems.push_back(KeyframeName(id) + ": stored under another id");
    if (id >= next_keyframe_id_) problems.push_back(KeyframeName(id) + ": id not yet assigned");
    if (keyframe.point_ids.size() != num_cameras() ||
        keyframe.features.num_cameras() != num_cameras()) {
      problems.push_back(KeyframeName(id) + ": camera count differs from the rig");
      continue;
    }
    for (size_t camera = 0; camera < num_cameras(); ++camera) {
      const std::vector<MapPointId>& slots = keyframe.point_ids[camera];
      if (slots.size() != keyframe.features.cameras[camera].size()) {
        problems.push_back(KeyframeName(id) + ": association count differs from keypoints");
        continue;
      }
      for (size_t keypoint = 0; keypoint < slots.size(); ++keypoint) {
        if (slots[keypoint] == kNoMapPoint) continue;
        const PointObservation observation{id, static_cast<int>(camera),
                                           static_cast<int>(keypoint)};
        const auto point = points_.find(slots[keypoint]);
        if (point == points_.end() ||
            std::find(point->second.observations.begin(), point->second.observations.end(),
                      observation) == point->second.observations.end()) {
          problems.push_back(KeyframeName(id) + " camera " + std::to_string(camera) + " keypoint " +
                             std::to_string(keypoint) + ": " + PointName(slots[keypoint]) +
                             " lacks the observation");
        }
      }
    }
  }
  for (const auto& [from, edges] : covisibility_) {
    if (keyframes_.count(from) == 0) {
      problems.push_back("covisibility: " + KeyframeName(from) + " missing");
    }
    for (const auto& [to, weight] : edges) {
      const auto expected = recount.find({std::min(from, to), std::max(from, to)});
      const int expected_weight = expected == recount.end() ? 0 : expected->second;
      if (weight != expected_weight || from == to || CovisibilityWeight(to, from) != weight) {
        problems.push_back("covisibility " + std::to_string(from) + "-" + std::to_string(to) +
                           ": weight " + std::to_string(weight) + ", recount " +
                           std::to_string(expected_weight));
      }
    }
  }
  for (const auto& [pair, weight] : recount) {
    if (CovisibilityWeight(pair.first, pair.second) != weight) {
      problems.push_back("covisibility " + std::to_string(pair.first) + "-" +
                         std::to_string(pair.second) + ": missing edge of weight " +
                         std::to_string(weight));
    }
  }
  return problems;
}

}  // namespace mcoo
