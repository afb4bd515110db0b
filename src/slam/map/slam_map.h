#pragma once

#include <cstdint>
#include <limits>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core/mat.hpp>

#include "graph/geometry/rigid3.h"
#include "slam/map/multi_frame_features.h"

namespace mcoo {

using KeyframeId = uint64_t;
using MapPointId = uint64_t;

// Marks a keypoint that is associated with no map point.
inline constexpr MapPointId kNoMapPoint = std::numeric_limits<MapPointId>::max();

// A keyframe: a multi-frame kept in the map with its pose and, per camera and
// keypoint, the map point it observes.
struct Keyframe {
  KeyframeId id = 0;
  int64_t timestamp_ns = 0;
  Rigid3d world_from_body;
  MultiFrameFeatures features;
  // point_ids[camera][keypoint]: the observed map point or kNoMapPoint.
  std::vector<std::vector<MapPointId>> point_ids;
  // object_keys[camera][keypoint]: ObjectTagger key of the detection the
  // keypoint lies in (-1: none); empty unless object-aided matching tagged
  // this keyframe.
  std::vector<std::vector<int32_t>> object_keys;
};

// One observation of a map point: keypoint `keypoint` of camera `camera` in a keyframe.
struct PointObservation {
  KeyframeId keyframe = 0;
  int camera = 0;
  int keypoint = 0;

  bool operator==(const PointObservation& other) const {
    return keyframe == other.keyframe && camera == other.camera && keypoint == other.keypoint;
  }
};

// A 3D point of the map with its observations.
struct SlamPoint {
  MapPointId id = 0;
  Eigen::Vector3d position_world = Eigen::Vector3d::Zero();
  cv::Mat descriptor;  // reference ORB descriptor, 1x32 CV_8U
  std::vector<PointObservation> observations;
  // Mean unit viewing direction (camera centre to point) over the
  // observations; zero when the point has none.
  Eigen::Vector3d normal_world = Eigen::Vector3d::Zero();
  KeyframeId first_keyframe = 0;  // the keyframe that created the point (for culling)
  int visible = 1;                // frames in whose view the point projected
  int found = 1;                  // frames in which it was matched

  double FoundRatio() const { return visible > 0 ? static_cast<double>(found) / visible : 0.0; }
};

// When recently created points are removed from the map (as ORB-SLAM's
// MapPointCulling).
struct MapPointCullingOptions {
  double min_found_ratio = 0.25;         // found / visible below this: cull
  int min_keyframes_since_creation = 2;  // points are judged once this many keyframes followed
  int min_observing_keyframes = 2;       // fewer distinct observing keyframes by then: cull

  // Throws InputError naming the field that is out of range.
  void Check() const;
};

// The SLAM map of an N-camera rig: keyframes, map points, the observations
// between them (kept consistent on both sides) and the covisibility graph
// (edge weight = number of map points two keyframes both observe), updated
// incrementally. Ids are assigned in increasing order and never reused.
// Unknown ids, out-of-range cameras or keypoints and taken keypoints throw
// InputError. Not thread-safe.
class SlamMap {
 public:
  // `body_from_cam`: the rig extrinsics, used for viewing directions.
  explicit SlamMap(std::vector<Rigid3d> body_from_cam);

  size_t num_cameras() const { return body_from_cam_.size(); }
  const std::vector<Rigid3d>& body_from_cam() const { return body_from_cam_; }
  const std::map<KeyframeId, Keyframe>& keyframes() const { return keyframes_; }
  const std::map<MapPointId, SlamPoint>& points() const { return points_; }

  bool HasKeyframe(KeyframeId id) const { return keyframes_.count(id) > 0; }
  bool HasPoint(MapPointId id) const { return points_.count(id) > 0; }
  const Keyframe& keyframe(KeyframeId id) const;
  const SlamPoint& point(MapPointId id) const;
  // Sets a keyframe's object keys (one vector per camera, one entry per
  // keypoint; see Keyframe::object_keys). Throws on a size mismatch.
  void SetObjectKeys(KeyframeId id, std::vector<std::vector<int32_t>> keys);

  // Adds a keyframe with no associations. `features` must have one entry per
  // rig camera, each with one descriptor row and bearing per keypoint.
  KeyframeId AddKeyframe(int64_t timestamp_ns, const Rigid3d& world_from_body,
                         MultiFrameFeatures features);
  // Removes a keyframe and its observations; points left without any
  // observation are removed too. Returns the ids of those points.
  std::vector<MapPointId> RemoveKeyframe(KeyframeId id);
  void SetKeyframePose(KeyframeId id, const Rigid3d& world_from_body);

  // Adds a point with no observations, created by keyframe `first_keyframe`.
  MapPointId AddPoint(const Eigen::Vector3d& position_world, const cv::Mat& descriptor,
                      KeyframeId first_keyframe);
  // Removes a point and all its observations.
  void RemovePoint(MapPointId id);
  void SetPointPosition(MapPointId id, const Eigen::Vector3d& position_world);

  // Associates keypoint (camera, keypoint) of a keyframe with a point. The
  // keypoint must be free; one keyframe may observe a point in several cameras.
  void AddObservation(MapPointId point, KeyframeId keyframe, int camera, int keypoint);
  // Dissociates the keypoint from the point; the point stays in the map even
  // without observations. Throws InputError when the association does not exist.
  void RemoveObservation(MapPointId point, KeyframeId keyframe, int camera, int keypoint);

  // Number of distinct keyframes observing a point.
  int NumObservingKeyframes(MapPointId id) const;

  // Sets the point's descriptor to the observed one with the smallest median
  // Hamming distance to the others (unchanged without observations).
  void UpdatePointDescriptor(MapPointId id);
  // Recomputes the mean viewing direction from the observing cameras' centres.
  void UpdatePointNormal(MapPointId id);

  // Counters for culling: the point projected into `count` more frames /
  // was matched in `count` more.
  void IncreaseVisible(MapPointId id, int count = 1);
  void IncreaseFound(MapPointId id, int count = 1);

  // Covisibility weight (shared points) between two keyframes, 0 if none.
  int CovisibilityWeight(KeyframeId a, KeyframeId b) const;
  // Keyframes sharing at least `min_weight` points with `id`, heaviest first
  // (ties by increasing id).
  std::vector<std::pair<KeyframeId, int>> Covisible(KeyframeId id, int min_weight = 1) const;
  // The `count` keyframes most covisible with `id`, heaviest first.
  std::vector<KeyframeId> LocalKeyframes(KeyframeId id, size_t count) const;

  // Points created at least min_keyframes_since_creation keyframe ids before
  // `current_keyframe` whose found ratio or number of observing keyframes is
  // too low. Ascending ids.
  std::vector<MapPointId> PointsToCull(const MapPointCullingOptions& options,
                                       KeyframeId current_keyframe) const;
  // Removes PointsToCull(...) and returns their ids.
  std::vector<MapPointId> CullPoints(const MapPointCullingOptions& options,
                                     KeyframeId current_keyframe);

  // Descriptions of every violated invariant (observations on both sides,
  // covisibility weights against a recount, descriptor shapes); empty when
  // the map is consistent. Linear in the map size: for tests and debugging.
  std::vector<std::string> CheckInvariants() const;

 private:
  Keyframe& MutableKeyframe(KeyframeId id);
  SlamPoint& MutablePoint(MapPointId id);
  // Observations of `point` by keyframe `keyframe` (any camera).
  static int CountObservationsBy(const SlamPoint& point, KeyframeId keyframe);
  // Adds `delta` to the covisibility of `keyframe` with every other keyframe observing `point`.
  void UpdateCovisibility(const SlamPoint& point, KeyframeId keyframe, int delta);
  void AddWeight(KeyframeId a, KeyframeId b, int delta);

  std::vector<Rigid3d> body_from_cam_;
  std::map<KeyframeId, Keyframe> keyframes_;
  std::map<MapPointId, SlamPoint> points_;
  std::map<KeyframeId, std::map<KeyframeId, int>> covisibility_;  // symmetric, no zeros
  KeyframeId next_keyframe_id_ = 0;
  MapPointId next_point_id_ = 0;
};

}  // namespace mcoo
