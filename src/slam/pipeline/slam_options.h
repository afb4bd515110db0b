#pragma once

// Options of the SLAM pipeline (`mcoo run`), grouped by stage. Every field
// has a working default; a YAML config file overrides any subset of them
// (see ReadSlamConfig and docs/slam.md for the keys).

#include <filesystem>
#include <string>

#include "slam/features/feature_extractor.h"
#include "slam/geometry/absolute_pose.h"
#include "slam/geometry/bundle_adjustment.h"
#include "slam/geometry/relative_pose.h"
#include "slam/geometry/triangulation.h"
#include "slam/map/slam_map.h"
#include "slam/matching/descriptor_matching.h"
#include "slam/matching/projection_matching.h"
#include "slam/objects/object_mapper.h"

namespace mcoo {

struct TrackingOptions {
  // Projection search around the motion-model prediction...
  ProjectionMatchOptions match;
  // ...widened to this radius when the first search finds too few matches.
  double wide_search_radius_px = 30.0;
  // Second search after the first pose estimate, in the local map.
  double fine_search_radius_px = 6.0;
  // Keyframes whose points make the local map: the reference keyframe, its
  // most covisible neighbours and the most recent ones, up to this many.
  int local_keyframes = 10;
  // Pose from the motion prior (refinement only) and, when it fails, RANSAC.
  AbsolutePoseOptions ransac;
  PoseRefinementOptions refinement;
  // Fewer inliers than this after the local-map stage: tracking is lost.
  int min_inliers = 25;
  // Relocalization: descriptor matching against this many keyframes
  // (most recent first), then generalized P3P RANSAC.
  int relocalization_keyframes = 20;
  int relocalization_min_inliers = 30;

  void Check() const;
};

struct KeyframeOptions {
  // A new keyframe once any of these is reached since the last one...
  double max_distance_m = 1.5;
  double max_rotation_deg = 10.0;
  int max_frames = 8;
  // ...or when the frame tracks fewer than this fraction of the map points
  // the reference keyframe observes (the view is changing).
  double min_tracked_ratio = 0.7;
  // But never closer than this many frames (0 = any frame).
  int min_frames = 0;

  void Check() const;
};

// Options of the local bundle adjustment that suit a sliding window (fewer
// iterations than a global one).
BundleAdjustmentOptions LocalBundleAdjustmentDefaults();

struct MappingOptions {
  // Triangulation of new points, within a multi-frame (overlapping cameras)
  // and across keyframes.
  TriangulationOptions triangulation;
  // Descriptor matching of unassociated keypoints for triangulation.
  DescriptorMatchOptions match;
  // New points are triangulated against this many covisible keyframes.
  int triangulation_keyframes = 4;
  // Triangulate across overlapping cameras of one multi-frame.
  bool intra_frame_triangulation = true;
  // Object-aided matching for triangulation: keypoints inside a detection
  // prefer partners inside detections of the same tracked object and never
  // match keypoints on another object (see ObjectTagger). Needs perception
  // (SlamSystem::SetPerceptionSource, or frames read with perception);
  // without it, matching is plain.
  bool object_aided_matching = false;
  // New keyframe's points projected into its neighbours to merge duplicates.
  double fusion_radius_px = 4.0;
  // Local bundle adjustment: keyframes optimized (the newest and its most
  // covisible neighbours); keyframes that observe their points but are not
  // in the window are held fixed.
  int local_ba_keyframes = 7;
  BundleAdjustmentOptions bundle_adjustment = LocalBundleAdjustmentDefaults();
  MapPointCullingOptions culling;
  // Run mapping in its own thread (false: synchronously after each keyframe,
  // deterministic; `mcoo run --sync`).
  bool async = true;
  // Async mapping: keyframes waiting for the mapping thread before tracking
  // waits for it to catch up (>= 1). Under fast motion keyframes come every
  // frame; an unbounded backlog would leave tracking with stale points and
  // local BA (skipped while keyframes wait) would never run.
  int max_queued_keyframes = 1;
  // Local BA waits while more keyframes are queued (they join its window),
  // but runs at least once every this many keyframes (>= 1).
  int max_keyframes_without_ba = 2;

  void Check() const;
};

struct InitializationOptions {
  // Points needed from overlapping cameras of one multi-frame to start a
  // metric map (rigs with overlap).
  int min_stereo_points = 80;
  // Two-view initialization (no overlap, or too few stereo points): matches
  // and the median parallax between the first and the current multi-frame.
  int min_matches = 100;
  double min_parallax_deg = 3.0;
  int min_points = 60;
  // One camera: the homography is chosen over the essential matrix when its
  // share of the two models' scores exceeds this (ORB-SLAM's 0.45; 1 never).
  double homography_ratio = 0.45;
  // Frames to wait for parallax before the first multi-frame is replaced.
  int max_frames = 30;
  RelativePoseOptions relative_pose;

  void Check() const;
};

// The ORB front end as the pipeline uses it: fewer pyramid levels and
// candidates than FeatureExtractorOptions' defaults, which keeps four
// 640x480 cameras within a 10 Hz budget on two cores.
FeatureExtractorOptions SlamFeatureDefaults();

struct SlamOptions {
  // ORB per camera for rigs of three or more cameras, where many cameras
  // share the work of constraining the pose...
  FeatureExtractorOptions features = SlamFeatureDefaults();
  // ...and for one- and two-camera rigs (mono, stereo), which need every
  // keypoint and the full scale pyramid.
  FeatureExtractorOptions features_narrow_rig;
  TrackingOptions tracking;
  KeyframeOptions keyframes;
  MappingOptions mapping;
  InitializationOptions initialization;
  // Object landmarks from the keyframes' detections (`mcoo run` after
  // tracking; the YAML section `objects` sets a subset, see docs/slam.md).
  objects::ObjectMapperOptions objects;
  // Threads for feature extraction and the cameras of tracking's
  // projection matching (0 = one per core).
  int threads = 0;
  // The angular thresholds above (the *_deg fields of tracking, mapping and
  // initialization) are tuned for cameras whose central pixel subtends this
  // angle (a 640-pixel-wide 200-degree fisheye). They are scaled by the
  // rig's finest central pixel angle over this value, so that they mean the
  // same number of pixels on a narrow pinhole camera; 0 uses them as given.
  double threshold_pixel_deg = 0.3;

  // Throws InputError naming the field ("mapping.local_ba_keyframes") that is
  // out of range.
  void Check() const;
};

// Reads a YAML file of overrides, e.g.
//   features: {max_features: 800}
//   mapping: {async: false, bundle_adjustment: {max_iterations: 20}}
// into `options` (fields not named keep their values). Unknown keys, wrong
// types and out-of-range values throw InputError naming the file and key.
void ReadSlamConfig(const std::filesystem::path& path, SlamOptions* options);
// The options with every angular threshold multiplied by `factor`.
SlamOptions ScaleAngularThresholds(const SlamOptions& options, double factor);

void ParseSlamConfig(const std::string& yaml, const std::string& source, SlamOptions* options);

// Every option as YAML (the effective configuration, readable back by
// ReadSlamConfig).
std::string SlamConfigToYaml(const SlamOptions& options);

}  // namespace mcoo
