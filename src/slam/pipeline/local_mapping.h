#pragma once

// The mapping stage of the SLAM pipeline as functions over a SlamMap, so
// that each step is testable on its own. The caller serializes access to the
// map (SlamSystem holds its map mutex around each call).

#include <utility>
#include <vector>

#include "slam/geometry/bundle_adjustment.h"
#include "slam/map/slam_map.h"
#include "slam/matching/descriptor_matching.h"
#include "slam/matching/object_tags.h"
#include "slam/pipeline/slam_options.h"
#include "slam/rig/rig.h"

namespace mcoo {

// Matches the features of two views (cameras of the same or of different
// keyframes) along the epipolar geometry given by their poses: for every
// keypoint of `a` (where `a_free` is true, or all when empty), the keypoints
// of `b` whose bearing lies within `max_epipolar_deg` of the epipolar plane
// and whose ray meets a's ray in front of both cameras are compared by
// Hamming distance; the best passes the distance and ratio tests of
// `options`, and each keypoint of `b` keeps only its best partner.
// With object tags (one per keypoint of each view, see ObjectTagger), a
// keypoint on an object skips candidates on other objects and takes the
// best candidate on its own object when that passes the tests among the
// own-object candidates alone; else the best of the rest.
std::vector<FeatureMatch> MatchEpipolar(const CameraFeatures& a, const Rigid3d& world_from_cam_a,
                                        const std::vector<bool>& a_free,
                                        const CameraFeatures& b, const Rigid3d& world_from_cam_b,
                                        const std::vector<bool>& b_free, double max_epipolar_deg,
                                        const DescriptorMatchOptions& options,
                                        const std::vector<int32_t>& tags_a = {},
                                        const std::vector<int32_t>& tags_b = {});

// Camera pairs of a rig whose fields of view overlap enough for points to be
// triangulated inside one multi-frame (the sampled overlap exceeds
// `min_overlap_fraction` of the smaller view and the baseline is non-zero).
// Pairs whose optical axes are more than `max_axis_angle_deg` apart (front
// and back fisheyes that only share their extreme edges) are left out.
std::vector<std::pair<int, int>> OverlappingCameraPairs(const Rig& rig,
                                                        double min_overlap_fraction = 0.02,
                                                        double max_axis_angle_deg = 120.0);

// Free (unassociated) keypoints of one camera of a keyframe.
std::vector<bool> FreeKeypoints(const Keyframe& keyframe, int camera);

// Triangulation in three steps, so that the expensive middle one runs
// without holding the map: plan which views to match (reads the map), match
// and triangulate (reads only keyframe features, which never change once a
// keyframe exists, and the copies in the tasks), then add the points
// (writes the map; keypoints taken meanwhile are skipped).
struct ViewPairTask {
  PointObservation a;  // keypoint field unused
  PointObservation b;
  const CameraFeatures* features_a = nullptr;
  const CameraFeatures* features_b = nullptr;
  Rigid3d world_from_body_a;
  Rigid3d world_from_body_b;
  std::vector<bool> free_a;
  std::vector<bool> free_b;
  // Resolved object keys per keypoint (empty: not object-aided).
  std::vector<int32_t> tags_a;
  std::vector<int32_t> tags_b;
};
struct PointCandidate {
  PointObservation a;
  PointObservation b;
  Eigen::Vector3d position_world = Eigen::Vector3d::Zero();
};
// Views of `keyframe` to match: its overlapping camera pairs (when
// `within`), and each camera against the same camera of the most covisible
// keyframes and the previous keyframe, plus overlapping pairs against the
// previous keyframe (when `across`). With a tagger, views of keyframes
// that carry object keys are matched object-aided.
std::vector<ViewPairTask> PlanTriangulation(const MappingOptions& options,
                                            const std::vector<std::pair<int, int>>& pairs,
                                            KeyframeId keyframe, bool within, bool across,
                                            const SlamMap& map,
                                            const ObjectTagger* tagger = nullptr);
std::vector<PointCandidate> MatchAndTriangulate(const MappingOptions& options,
                                                const std::vector<Rigid3d>& body_from_cam,
                                                const std::vector<ViewPairTask>& tasks);
// Returns the number of points added.
int AddTriangulatedPoints(const std::vector<PointCandidate>& candidates, SlamMap* map);

// New points from matches between overlapping cameras of one keyframe.
// Returns the number created.
int TriangulateWithinKeyframe(const MappingOptions& options,
                              const std::vector<std::pair<int, int>>& pairs, KeyframeId keyframe,
                              SlamMap* map);

// New points from matches between the keyframe and its most covisible
// neighbours (each camera against the same camera and the overlapping ones).
int TriangulateAcrossKeyframes(const MappingOptions& options,
                               const std::vector<std::pair<int, int>>& pairs, KeyframeId keyframe,
                               SlamMap* map);

// Projects the points of the keyframe's neighbours into it and associates
// them with free keypoints that match (duplicates of points it already has
// are merged into the older point). Returns the associations added.
int FuseNeighbourPoints(const MappingOptions& options, const Rig& rig, KeyframeId keyframe,
                        SlamMap* map);

// A local bundle adjustment problem copied out of the map, so that it can be
// solved without holding the map.
struct LocalBundle {
  BundleAdjustmentData data;
  std::vector<KeyframeId> keyframes;  // per data.world_from_body
  std::vector<MapPointId> points;     // per data.points_in_world
  // Per observation: which map observation it is.
  std::vector<PointObservation> observations;
};

// The window of `keyframe` and its most covisible neighbours (optimized),
// the points they observe, and the other keyframes observing those points
// (held fixed, as is keyframe `fixed_gauge` when in the window).
LocalBundle BuildLocalBundle(const SlamMap& map, KeyframeId keyframe, int window,
                             KeyframeId fixed_gauge);
// Writes the optimized poses and points back (skipping any removed since)
// and removes the observations the adjustment marked as outliers. Returns
// the number of observations removed.
int ApplyLocalBundle(const LocalBundle& bundle, const BundleAdjustmentSummary& summary,
                     SlamMap* map);

}  // namespace mcoo
