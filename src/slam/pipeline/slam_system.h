#pragma once

// The multi-camera visual SLAM pipeline: one pose per multi-frame (the rig
// body), all cameras constraining it jointly, for rigs of 1..N cameras of any
// supported lens model, overlapping or not.
//
//   SlamSystem slam(rig, options);
//   while (auto frame = reader->Next()) {
//     FrameResult result = slam.Track(*frame);
//   }
//   slam.Finish();                       // drains the mapping thread
//   Trajectory trajectory = slam.FrameTrajectory();
//
// Tracking (the caller's thread): ORB per camera in parallel -> bearings ->
// motion-model prediction -> projection matching against the local map in
// every camera -> pose refinement from the prior, generalized P3P RANSAC when
// that fails -> a second, finer local-map search and refinement. Lost frames
// try relocalization against recent keyframes. Mapping (its own thread, or
// synchronously with options.mapping.async = false): new keyframes get
// points from overlapping cameras and from covisible keyframes, duplicates
// are fused, a local bundle adjustment refines the window, weak points are
// culled.

#include <atomic>
#include <condition_variable>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <thread>
#include <vector>

#include "graph/trajectory/trajectory_io.h"
#include "slam/map/slam_map.h"
#include "slam/matching/object_tags.h"
#include "slam/objects/object_mapper.h"
#include "slam/pipeline/slam_options.h"
#include "slam/pipeline/stage_timer.h"
#include "slam/rig/rig.h"
#include "slam/sequence/sequence.h"

namespace mcoo {

enum class TrackingState {
  kNotInitialized,  // no map yet
  kTracking,        // pose estimated against the map
  kLost,            // no pose for this frame (relocalization failed)
};
std::string_view TrackingStateName(TrackingState state);  // "not_initialized", ...

// The angle (degrees) the central pixel of the rig's finest camera subtends.
double FinestPixelAngleDeg(const Rig& rig);

// What tracking did with one multi-frame.
struct FrameResult {
  size_t index = 0;  // position in the sequence listing
  int64_t frame = 0;
  int64_t timestamp_ns = 0;
  TrackingState state = TrackingState::kNotInitialized;
  std::optional<Rigid3d> world_from_body;  // when tracked (or the map started here)
  bool initialized = false;                // the map was created at this frame
  bool relocalized = false;                // pose found by relocalization
  bool keyframe = false;                   // became a keyframe
  int cameras_with_images = 0;
  int keypoints = 0;
  int matches = 0;  // local-map matches after the fine search
  int inliers = 0;  // of which inliers of the pose
  std::vector<int> inliers_per_camera;
  // Milliseconds from the call of Track() until the pose was known (0 when
  // no pose was found; then Track() itself is the latency).
  double pose_ms = 0.0;
};

// A stretch of frames without a pose.
struct LostInterval {
  int64_t first_frame = 0;
  int64_t last_frame = 0;
  int64_t first_timestamp_ns = 0;
  int64_t last_timestamp_ns = 0;
  size_t frames = 0;
  bool recovered = false;  // tracking resumed (relocalization) afterwards
};

// `options` with what the rig says filled in where they leave it open: the
// body's up (ObjectMapperOptions::body_up) from Rig::body_up.
objects::ObjectMapperOptions ObjectOptionsForRig(const objects::ObjectMapperOptions& options,
                                                 const Rig& rig);

class SlamSystem {
 public:
  // Throws InputError for invalid options or an empty rig.
  SlamSystem(Rig rig, SlamOptions options);
  ~SlamSystem();
  SlamSystem(const SlamSystem&) = delete;
  SlamSystem& operator=(const SlamSystem&) = delete;

  // Processes the next multi-frame (in time order). Cameras without an image
  // are skipped; a frame without any image is reported lost. Never throws for
  // bad images; throws InputError only for a frame whose camera count differs
  // from the rig's.
  FrameResult Track(const MultiFrame& frame);

  // Waits until mapping has processed every keyframe (no-op in sync mode).
  void Finish();

  const Rig& rig() const { return rig_; }
  const SlamOptions& options() const { return options_; }
  // The map; call after Finish() (not synchronized with the mapping thread).
  const SlamMap& map() const { return map_; }
  const StageTimer& timer() const { return timer_; }
  const std::vector<FrameResult>& results() const { return results_; }
  std::vector<LostInterval> LostIntervals() const;

  // Every tracked frame's world_from_body, expressed relative to its
  // reference keyframe and so refreshed by the keyframe's optimized pose.
  Trajectory FrameTrajectory() const;
  Trajectory KeyframeTrajectory() const;
  // Source frame number of each keyframe.
  const std::map<KeyframeId, int64_t>& keyframe_frames() const { return keyframe_frames_; }
  // Listing index (MultiFrame::index) of each keyframe.
  const std::map<KeyframeId, size_t>& keyframe_indices() const { return keyframe_indices_; }
  // Keyframes whose multi-frame came with perception (detections).
  size_t keyframes_with_perception() const;
  bool HasKeyframePerception(KeyframeId id) const;
  // Where the mapping stage reads a new keyframe's perception (by listing
  // index, MultiFrame::index) when `mapping.object_aided_matching` is on and
  // the frame came without it; called from the mapping thread, so it must
  // be safe to call while the tracking thread reads frames. Errors it
  // throws are logged and the keyframe is matched without objects.
  using PerceptionSource = std::function<std::optional<FramePerception>(size_t index)>;
  void SetPerceptionSource(PerceptionSource source) { perception_source_ = std::move(source); }
  // Keyframes the mapping stage tagged for object-aided matching.
  size_t object_tagged_keyframes() const { return object_tagged_keyframes_; }
  // Gives a keyframe its perception after the fact (frames read without
  // perception, detections read for the keyframes only). Ignores unknown
  // keyframes.
  void SetKeyframePerception(KeyframeId id, FramePerception perception);

  // Object landmarks from the keyframes' detections: every keyframe with
  // perception, in time order, at its final (optimized) pose, with the map
  // points whose keypoints fall inside each detection's outline (else box), through the
  // three-stage association of ObjectMapper; then a final optimization and
  // pruning. Call after Finish(). The objects' body up is the options', else
  // the rig's (ObjectOptionsForRig). With a `timer`, records the stage's
  // parts: objects_points and objects_keyframe (association and incremental
  // estimation) per keyframe, objects_ground and objects_optimize (the final
  // optimization, merging and pruning) once.
  objects::ObjectMapper MapObjects(const objects::ObjectMapperOptions& options = {},
                                   StageTimer* timer = nullptr) const;
  // The embedding model the keyframes' perception names (the earliest
  // keyframe's that names one; "" when none does). Keyframes naming another
  // are logged.
  std::string PerceptionEmbeddingModel() const;

 private:
  std::vector<CameraFeatures> ExtractAll(const MultiFrame& frame);
  bool TryInitialize(const MultiFrame& frame, MultiFrameFeatures* features, FrameResult* result);
  bool InitializeFromOverlap(const MultiFrame& frame, MultiFrameFeatures* features);
  bool InitializeTwoView(const MultiFrame& frame, MultiFrameFeatures* features);
  // Local-map tracking from a pose prior; fills matches (keypoint -> point).
  bool TrackLocalMap(const MultiFrameFeatures& features, const Rigid3d& prior, bool wide_first,
                     Rigid3d* pose, std::vector<std::vector<MapPointId>>* associations,
                     FrameResult* result);
  bool Relocalize(const MultiFrameFeatures& features, Rigid3d* pose);
  bool NeedKeyframe(const Rigid3d& pose, int tracked_points, int64_t frame_index) const;
  KeyframeId InsertKeyframe(const MultiFrame& frame, const Rigid3d& pose, MultiFrameFeatures features,
                            const std::vector<std::vector<MapPointId>>& associations);
  void ProcessKeyframe(KeyframeId id, bool more_pending);
  // Object-aided matching: tags the keyframe's keypoints with object keys
  // from its perception (mapping thread).
  void TagKeyframeObjects(KeyframeId id);
  void MappingLoop();
  // Remembers which multi-frame a new keyframe came from (and its perception).
  void RecordKeyframeSource(KeyframeId id, const MultiFrame& frame);
  // Async mapping: blocks until at most `max_queued` keyframes wait and,
  // with `idle`, none is in progress either. No-op in sync mode.
  void WaitForMapping(size_t max_queued, bool idle);
  // Async mapping has keyframes queued or in progress.
  bool MappingPending();

  Rig rig_;
  SlamOptions options_;
  std::vector<Rigid3d> body_from_cam_;
  // Threads of feature extraction and projection matching (>= 1).
  int tracking_threads_ = 1;
  std::vector<cv::Mat> masks_;
  // Camera pairs whose views overlap (for triangulation inside a multi-frame).
  std::vector<std::pair<int, int>> overlapping_pairs_;

  // The map; structure changes only in the mapping stage, under map_mutex_.
  mutable std::mutex map_mutex_;
  SlamMap map_;

  // Tracking state (tracking thread only).
  TrackingState state_ = TrackingState::kNotInitialized;
  std::optional<Rigid3d> last_pose_;
  std::optional<Rigid3d> velocity_;  // last_from_previous body motion per frame
  int64_t last_timestamp_ns_ = 0;
  double frame_period_ns_ = 0.0;  // median spacing of tracked frames, for dropped frames
  // The latest keyframe: frames are stored relative to it.
  KeyframeId reference_keyframe_ = 0;
  int64_t last_keyframe_index_ = 0;
  int reference_tracked_points_ = 0;
  // Two-view initialization reference.
  std::optional<MultiFrame> init_frame_;
  std::optional<MultiFrameFeatures> init_features_;
  size_t init_attempts_ = 0;

  struct FrameRecord {
    int64_t timestamp_ns = 0;
    KeyframeId reference = 0;
    Rigid3d reference_from_body;
  };
  std::vector<FrameRecord> frame_records_;
  std::vector<FrameResult> results_;
  std::map<KeyframeId, int64_t> keyframe_frames_;
  std::map<KeyframeId, size_t> keyframe_indices_;
  std::map<KeyframeId, FramePerception> keyframe_perception_;
  // Guards the three maps above (tracking thread writes, mapping reads).
  mutable std::mutex source_mutex_;
  PerceptionSource perception_source_;
  // Mapping thread only.
  ObjectTagger tagger_;
  std::atomic<size_t> object_tagged_keyframes_{0};

  StageTimer timer_;

  // Mapping thread.
  std::thread mapping_thread_;
  std::mutex queue_mutex_;
  std::condition_variable queue_cv_;
  std::condition_variable idle_cv_;
  std::deque<KeyframeId> queue_;
  bool mapping_busy_ = false;
  // Keyframes mapped since the last local BA (mapping thread only).
  int keyframes_since_ba_ = 0;
  bool stop_ = false;
};

}  // namespace mcoo
