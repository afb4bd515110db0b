#include "slam/pipeline/slam_system.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <set>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <spdlog/spdlog.h>

#include "graph/util/error.h"
#include "graph/util/parallel.h"
#include "slam/geometry/triangulation.h"
#include "slam/matching/hamming.h"
#include "slam/objects/ground.h"
#include "slam/pipeline/local_mapping.h"

namespace mcoo {
namespace {

constexpr double kRadToDeg = 180.0 / M_PI;

double RotationAngleDeg(const Eigen::Quaterniond& rotation) {
  return Eigen::AngleAxisd(rotation.normalized()).angle() * kRadToDeg;
}

// body motion applied `steps` times (constant velocity over dropped frames).
Rigid3d Repeat(const Rigid3d& motion, int steps) {
  Rigid3d result;
  for (int s = 0; s < steps; ++s) result = result * motion;
  return result;
}

// The per-step motion of `motion` spread over `steps` equal steps: the
// translation divided, and the rotation angle divided about the same axis
// (exact for the rotation; the translation is a fine approximation for the
// small per-frame rotations of a vehicle).
Rigid3d PerStep(const Rigid3d& motion, int steps) {
  if (steps <= 1) return motion;
  const Eigen::AngleAxisd angle_axis(motion.rotation);
  return Rigid3d(
      Eigen::Quaterniond(Eigen::AngleAxisd(angle_axis.angle() / steps, angle_axis.axis())),
      motion.translation / steps);
}

void SortByTime(Trajectory* trajectory) {
  std::stable_sort(trajectory->poses.begin(), trajectory->poses.end(),
                   [](const StampedPose& a, const StampedPose& b) {
                     return a.timestamp_ns < b.timestamp_ns;
                   });
}

cv::Mat ToGray(const cv::Mat& image) {
  if (image.empty() || image.type() == CV_8UC1) return image;
  cv::Mat gray;
  if (image.depth() != CV_8U) {
    cv::Mat scaled;
    double low = 0.0;
    double high = 0.0;
    cv::minMaxLoc(image.reshape(1), &low, &high);
    image.convertTo(scaled, CV_8U, high > low ? 255.0 / (high - low) : 1.0,
                    high > low ? -low * 255.0 / (high - low) : 0.0);
    return ToGray(scaled);
  }
  if (image.channels() == 3) {
    cv::cvtColor(image, gray, cv::COLOR_BGR2GRAY);
  } else if (image.channels() == 4) {
    cv::cvtColor(image, gray, cv::COLOR_BGRA2GRAY);
  } else {
    cv::extractChannel(image, gray, 0);
  }
  return gray;
}

}  // namespace

double FinestPixelAngleDeg(const Rig& rig) {
  double finest = 0.0;
  for (const RigCamera& camera : rig.cameras()) {
    const Eigen::Vector2d centre(0.5 * camera.model->width(), 0.5 * camera.model->height());
    const auto a = camera.model->Unproject(centre);
    const auto b = camera.model->Unproject(centre + Eigen::Vector2d(1.0, 0.0));
    if (!a || !b) continue;
    const double angle =
        std::acos(std::clamp(a->normalized().dot(b->normalized()), -1.0, 1.0)) * kRadToDeg;
    if (angle > 0.0 && (finest == 0.0 || angle < finest)) finest = angle;
  }
  return finest;
}

std::string_view TrackingStateName(TrackingState state) {
  switch (state) {
    case TrackingState::kNotInitialized:
      return "not_initialized";
    case TrackingState::kTracking:
      return "tracking";
    case TrackingState::kLost:
      return "lost";
  }
  return "unknown";
}

SlamSystem::SlamSystem(Rig rig, SlamOptions options)
    : rig_(std::move(rig)), options_(std::move(options)), map_([&] {
        std::vector<Rigid3d> extrinsics;
        for (const RigCamera& camera : rig_.cameras()) extrinsics.push_back(camera.body_from_cam);
        return extrinsics;
      }()) {
  options_.Check();
  if (rig_.empty()) ThrowInputError("rig", "has no cameras");
  if (options_.threshold_pixel_deg > 0.0) {
    const double pixel_deg = FinestPixelAngleDeg(rig_);
    if (pixel_deg > 0.0) {
      options_ = ScaleAngularThresholds(options_, pixel_deg / options_.threshold_pixel_deg);
    }
  }
  body_from_cam_ = map_.body_from_cam();
  tracking_threads_ = WorkerCount(options_.threads);
  for (const RigCamera& camera : rig_.cameras()) {
    cv::Mat mask;
    if (!camera.mask_path.empty()) {
      mask = cv::imread(camera.mask_path.string(), cv::IMREAD_GRAYSCALE);
      if (mask.empty()) {
        ThrowInputError(camera.mask_path.string(),
                        "cannot read the ignore-mask of camera " + camera.name);
      }
    }
    masks_.push_back(mask);
  }
  overlapping_pairs_ = OverlappingCameraPairs(rig_);
  if (options_.mapping.async) mapping_thread_ = std::thread([this] { MappingLoop(); });
}

SlamSystem::~SlamSystem() {
  {
    std::lock_guard<std::mutex> lock(queue_mutex_);
    stop_ = true;
  }
  queue_cv_.notify_all();
  if (mapping_thread_.joinable()) mapping_thread_.join();
}

std::vector<CameraFeatures> SlamSystem::ExtractAll(const MultiFrame& frame) {
  const size_t cameras = rig_.size();
  std::vector<CameraFeatures> features(cameras);
  ParallelFor(cameras, static_cast<size_t>(tracking_threads_), [&](size_t c) {
    const cv::Mat gray = ToGray(frame.images[c]);
    if (gray.empty()) return;
    cv::Mat mask = masks_[c];
    if (!mask.empty() && mask.size() != gray.size()) mask = cv::Mat();
    try {
      features[c] = ExtractFeatures(gray, mask, *rig_.camera(c).model,
                                    cameras >= 3 ? options_.features
                                                 : options_.features_narrow_rig);
    } catch (const InputError& error) {
      spdlog::warn("frame {}: camera {}: {}", frame.frame, rig_.camera(c).name, error.what());
    }
  });
  return features;
}

FrameResult SlamSystem::Track(const MultiFrame& frame) {
  if (frame.images.size() != rig_.size()) {
    ThrowInputError("frame " + std::to_string(frame.frame),
                    "has " + std::to_string(frame.images.size()) + " images for a rig of " +
                        std::to_string(rig_.size()) + " cameras");
  }
  ScopedStage total(&timer_, "track_total");
  // Until the pose is known (what a consumer waits for); track_total adds
  // the keyframe insertion, and with async mapping any wait for it.
  ScopedStage pose_latency(&timer_, "track_pose");
  FrameResult result;
  result.index = frame.index;
  result.frame = frame.frame;
  result.timestamp_ns = frame.timestamp_ns;
  result.cameras_with_images = static_cast<int>(frame.NumImages());

  MultiFrameFeatures features;
  {
    ScopedStage stage(&timer_, "features");
    features.cameras = ExtractAll(frame);
  }
  result.keypoints = static_cast<int>(features.num_keypoints());

  if (state_ == TrackingState::kNotInitialized) {
    ScopedStage stage(&timer_, "initialize");
    if (TryInitialize(frame, &features, &result)) {
      state_ = TrackingState::kTracking;
    }
    results_.push_back(result);
    return result;
  }

  // Motion-model prediction, stretched over dropped frames.
  int steps = 1;
  if (frame_period_ns_ > 0.0 && last_timestamp_ns_ > 0) {
    steps = std::clamp(static_cast<int>(std::lround(
                           static_cast<double>(frame.timestamp_ns - last_timestamp_ns_) /
                           frame_period_ns_)),
                       1, 10);
  }
  Rigid3d pose;
  std::vector<std::vector<MapPointId>> associations;
  bool tracked = false;
  if (state_ == TrackingState::kTracking && last_pose_) {
    const Rigid3d prior = *last_pose_ * Repeat(velocity_.value_or(Rigid3d()), steps);
    ScopedStage stage(&timer_, "track_local_map");
    tracked = TrackLocalMap(features, prior, false, &pose, &associations, &result);
    if (!tracked) {
      // A sudden motion change: search around the last pose with a wide window.
      tracked = TrackLocalMap(features, *last_pose_, true, &pose, &associations, &result);
    }
    if (!tracked && MappingPending()) {
      // Fast motion: the newest keyframes' points are still being
      // triangulated. Wait for them and retry before relocalizing.
      ScopedStage wait(&timer_, "wait_for_mapping");
      WaitForMapping(0, true);
      tracked = TrackLocalMap(features, prior, true, &pose, &associations, &result);
    }
  }
  if (!tracked) {
    ScopedStage stage(&timer_, "relocalize");
    Rigid3d relocalized;
    if (Relocalize(features, &relocalized)) {
      tracked = TrackLocalMap(features, relocalized, false, &pose, &associations, &result);
      result.relocalized = tracked;
    }
  }

  if (!tracked) {
    if (state_ != TrackingState::kLost) {
      spdlog::warn("frame {}: tracking lost ({} keypoints in {} cameras, {} inliers)", frame.frame,
                   result.keypoints, result.cameras_with_images, result.inliers);
    }
    state_ = TrackingState::kLost;
    result.state = TrackingState::kLost;
    velocity_.reset();
    results_.push_back(result);
    return result;
  }
  if (state_ == TrackingState::kLost) {
    spdlog::info("frame {}: relocalized with {} inliers", frame.frame, result.inliers);
  }
  state_ = TrackingState::kTracking;
  result.state = TrackingState::kTracking;
  result.world_from_body = pose;
  if (last_pose_ && !result.relocalized) {
    velocity_ = PerStep(last_pose_->Inverse() * pose, steps);
  }
  if (last_timestamp_ns_ > 0 && frame.timestamp_ns > last_timestamp_ns_) {
    const double period = static_cast<double>(frame.timestamp_ns - last_timestamp_ns_) / steps;
    frame_period_ns_ = frame_period_ns_ > 0.0 ? std::min(frame_period_ns_, period) : period;
  }
  last_pose_ = pose;
  last_timestamp_ns_ = frame.timestamp_ns;

  result.pose_ms = pose_latency.Stop();
  const int tracked_points = result.inliers;
  reference_tracked_points_ = std::max(reference_tracked_points_, tracked_points);
  if (NeedKeyframe(pose, tracked_points, static_cast<int64_t>(frame.index))) {
    ScopedStage stage(&timer_, "insert_keyframe");
    InsertKeyframe(frame, pose, std::move(features), associations);
    result.keyframe = true;
  }
  spdlog::debug("frame {}: {} keypoints, {} matches, {} inliers{}", frame.frame, result.keypoints,
                result.matches, result.inliers, result.keyframe ? ", keyframe" : "");
  {
    std::lock_guard<std::mutex> lock(map_mutex_);
    const Keyframe& reference = map_.keyframe(reference_keyframe_);
    frame_records_.push_back(
        {frame.timestamp_ns, reference_keyframe_, reference.world_from_body.Inverse() * pose});
  }
  results_.push_back(result);
  return result;
}

bool SlamSystem::TryInitialize(const MultiFrame& frame, MultiFrameFeatures* features,
                               FrameResult* result) {
  if (features->num_keypoints() == 0) return false;
  if (!overlapping_pairs_.empty() && InitializeFromOverlap(frame, features)) {
    result->initialized = true;
    result->keyframe = true;
    result->state = TrackingState::kTracking;
    result->world_from_body = last_pose_;
    return true;
  }
  if (InitializeTwoView(frame, features)) {
    result->initialized = true;
    result->keyframe = true;
    result->state = TrackingState::kTracking;
    result->world_from_body = last_pose_;
    return true;
  }
  return false;
}

bool SlamSystem::InitializeFromOverlap(const MultiFrame& frame, MultiFrameFeatures* features) {
  std::lock_guard<std::mutex> lock(map_mutex_);
  const KeyframeId id = map_.AddKeyframe(frame.timestamp_ns, Rigid3d(), *features);
  const int created = TriangulateWithinKeyframe(options_.mapping, overlapping_pairs_, id, &map_);
  if (created < options_.initialization.min_stereo_points) {
    map_.RemoveKeyframe(id);
    spdlog::debug("frame {}: {} points from overlapping cameras, need {}", frame.frame, created,
                  options_.initialization.min_stereo_points);
    return false;
  }
  spdlog::info("frame {}: map initialized from overlapping cameras with {} points", frame.frame,
               created);
  for (const auto& [point_id, point] : map_.points()) map_.UpdatePointDescriptor(point_id);
  reference_keyframe_ = id;
  last_keyframe_index_ = static_cast<int64_t>(frame.index);
  reference_tracked_points_ = created;
  RecordKeyframeSource(id, frame);
  last_pose_ = Rigid3d();
  last_timestamp_ns_ = frame.timestamp_ns;
  frame_records_.push_back({frame.timestamp_ns, id, Rigid3d()});
  return true;
}

bool SlamSystem::InitializeTwoView(const MultiFrame& frame, MultiFrameFeatures* features) {
  const InitializationOptions& options = options_.initialization;
  if (!init_features_ || init_attempts_ >= static_cast<size_t>(options.max_frames)) {
    init_frame_ = frame;
    init_features_ = *features;
    init_attempts_ = 0;
    return false;
  }
  ++init_attempts_;
  // Matches per camera (the same camera in both multi-frames).
  std::vector<RelativeCorrespondence> correspondences;
  std::vector<std::pair<int, int>> keypoints;  // (keypoint in first, keypoint in second)
  DescriptorMatchOptions match = options_.mapping.match;
  match.mutual_check = true;
  std::vector<double> angles;
  for (size_t c = 0; c < rig_.size(); ++c) {
    const CameraFeatures& first = init_features_->cameras[c];
    const CameraFeatures& second = features->cameras[c];
    if (first.size() == 0 || second.size() == 0) continue;
    for (const FeatureMatch& m : MatchDescriptors(match, first, second)) {
      RelativeCorrespondence correspondence;
      correspondence.camera1 = static_cast<int>(c);
      correspondence.camera2 = static_cast<int>(c);
      correspondence.bearing1_in_cam = first.bearings[static_cast<size_t>(m.index_a)];
      correspondence.bearing2_in_cam = second.bearings[static_cast<size_t>(m.index_b)];
      angles.push_back(std::acos(std::clamp(
                           correspondence.bearing1_in_cam.dot(correspondence.bearing2_in_cam),
                           -1.0, 1.0)) *
                       kRadToDeg);
      correspondences.push_back(correspondence);
      keypoints.emplace_back(m.index_a, m.index_b);
    }
  }
  if (static_cast<int>(correspondences.size()) < options.min_matches) {
    // Too few matches left: the view changed, start again from here.
    if (static_cast<int>(correspondences.size()) < options.min_matches / 2) {
      init_frame_ = frame;
      init_features_ = *features;
      init_attempts_ = 0;
    }
    return false;
  }
  std::nth_element(angles.begin(), angles.begin() + angles.size() / 2, angles.end());
  if (angles[angles.size() / 2] < options.min_parallax_deg) return false;

  std::optional<RelativePoseResult> relative;
  Rigid3d first_from_second;
  if (rig_.size() == 1) {
    // Essential matrix or homography, whichever explains the matches
    // better (a planar road ahead, little parallax).
    if (std::optional<CentralTwoViewResult> two_view =
            EstimateCentralTwoViewPose(options.relative_pose, correspondences,
                                       options.homography_ratio)) {
      spdlog::debug("frame {}: two-view {} model (homography share {:.2f})", frame.frame,
                    TwoViewModelName(two_view->model), two_view->homography_ratio);
      relative = std::move(two_view->pose);
    }
    if (relative) {
      first_from_second =
          body_from_cam_[0] * relative->first_from_second * body_from_cam_[0].Inverse();
    }
  } else {
    relative = EstimateGeneralizedRelativePose(options.relative_pose, body_from_cam_,
                                               correspondences);
    if (relative) first_from_second = relative->first_from_second;
  }
  if (!relative) return false;

  std::lock_guard<std::mutex> lock(map_mutex_);
  const KeyframeId first_id =
      map_.AddKeyframe(init_frame_->timestamp_ns, Rigid3d(), *init_features_);
  const KeyframeId second_id = map_.AddKeyframe(frame.timestamp_ns, first_from_second, *features);
  int created = 0;
  for (size_t i = 0; i < correspondences.size(); ++i) {
    if (!relative->inlier_mask[i]) continue;
    const RelativeCorrespondence& c = correspondences[i];
    std::vector<BearingRay> rays(2);
    rays[0].world_from_body = Rigid3d();
    rays[0].body_from_cam = body_from_cam_[static_cast<size_t>(c.camera1)];
    rays[0].bearing_in_cam = c.bearing1_in_cam;
    rays[1].world_from_body = first_from_second;
    rays[1].body_from_cam = body_from_cam_[static_cast<size_t>(c.camera2)];
    rays[1].bearing_in_cam = c.bearing2_in_cam;
    const auto point = TriangulateBearings(options_.mapping.triangulation, rays);
    if (!point) continue;
    const MapPointId id = map_.AddPoint(
        point->point_in_world,
        init_features_->cameras[static_cast<size_t>(c.camera1)]
            .descriptors.row(keypoints[i].first)
            .clone(),
        first_id);
    map_.AddObservation(id, first_id, c.camera1, keypoints[i].first);
    map_.AddObservation(id, second_id, c.camera2, keypoints[i].second);
    map_.UpdatePointNormal(id);
    ++created;
  }
  if (created < options.min_points) {
    map_.RemoveKeyframe(second_id);
    map_.RemoveKeyframe(first_id);
    return false;
  }
  // Refine both views and all points together (the first view fixed).
  LocalBundle bundle = BuildLocalBundle(map_, second_id, 2, first_id);
  BundleAdjustmentOptions ba = options_.mapping.bundle_adjustment;
  ba.max_iterations = 30;
  const BundleAdjustmentSummary summary = BundleAdjust(ba, &bundle.data);
  ApplyLocalBundle(bundle, summary, &map_);
  spdlog::info("frame {}: map initialized from two views (frames {} and {}) with {} points",
               frame.frame, init_frame_->frame, frame.frame, created);

  RecordKeyframeSource(first_id, *init_frame_);
  RecordKeyframeSource(second_id, frame);
  // The first view's frame was reported not initialized; record it now.
  frame_records_.push_back({init_frame_->timestamp_ns, first_id, Rigid3d()});
  reference_keyframe_ = second_id;
  last_keyframe_index_ = static_cast<int64_t>(frame.index);
  reference_tracked_points_ = created;
  const Rigid3d second_pose = map_.keyframe(second_id).world_from_body;
  frame_records_.push_back({frame.timestamp_ns, second_id, Rigid3d()});
  last_pose_ = second_pose;
  last_timestamp_ns_ = frame.timestamp_ns;
  // Constant velocity over the initialization baseline.
  const int steps = std::max<int>(1, static_cast<int>(frame.index - init_frame_->index));
  velocity_ = PerStep(second_pose, steps);
  init_frame_.reset();
  init_features_.reset();
  return true;
}

bool SlamSystem::TrackLocalMap(const MultiFrameFeatures& features, const Rigid3d& prior,
                               bool wide_first, Rigid3d* pose,
                               std::vector<std::vector<MapPointId>>* associations,
                               FrameResult* result) {
  const TrackingOptions& options = options_.tracking;
  // The local map: points of the reference keyframe, its covisible
  // neighbours and the latest keyframes.
  std::vector<ProjectionQuery> queries;
  std::vector<MapPointId> query_ids;
  {
    std::lock_guard<std::mutex> lock(map_mutex_);
    std::vector<KeyframeId> local = map_.LocalKeyframes(
        reference_keyframe_, static_cast<size_t>(options.local_keyframes));
    local.push_back(reference_keyframe_);
    int recent = 0;
    for (auto it = map_.keyframes().rbegin(); it != map_.keyframes().rend() && recent < 3;
         ++it, ++recent) {
      local.push_back(it->first);
    }
    std::vector<MapPointId> ids;
    for (const KeyframeId id : local) {
      if (!map_.HasKeyframe(id)) continue;
      for (const auto& camera_ids : map_.keyframe(id).point_ids) {
        for (const MapPointId point : camera_ids) {
          if (point != kNoMapPoint) ids.push_back(point);
        }
      }
    }
    std::sort(ids.begin(), ids.end());
    ids.erase(std::unique(ids.begin(), ids.end()), ids.end());
    // The descriptors are copied (mapping may update them meanwhile) into
    // one block; each query holds a row of it.
    cv::Mat descriptors(static_cast<int>(ids.size()), kOrbDescriptorBytes, CV_8U);
    queries.reserve(ids.size());
    query_ids.reserve(ids.size());
    for (const MapPointId id : ids) {
      const SlamPoint& point = map_.point(id);
      const int row = static_cast<int>(queries.size());
      point.descriptor.copyTo(descriptors.row(row));
      queries.push_back({point.position_world, descriptors.row(row)});
      query_ids.push_back(id);
    }
  }
  if (queries.empty()) return false;

  ProjectionMatchOptions match = options.match;
  match.threads = std::min(tracking_threads_, 64);
  if (wide_first) match.search_radius_px = options.wide_search_radius_px;
  std::vector<ProjectionMatch> matches = MatchByProjection(match, rig_, prior, features, queries);
  if (!wide_first && static_cast<int>(matches.size()) < 2 * options.min_inliers) {
    match.search_radius_px = options.wide_search_radius_px;
    matches = MatchByProjection(match, rig_, prior, features, queries);
  }
  std::vector<BearingPointCorrespondence> correspondences =
      ToCorrespondences(matches, features, queries);
  std::optional<AbsolutePoseResult> estimate;
  if (static_cast<int>(correspondences.size()) >= options.min_inliers) {
    estimate = RefineGeneralizedAbsolutePose(options.refinement, body_from_cam_, correspondences,
                                             prior);
    if (!estimate || estimate->num_inliers < options.min_inliers ||
        estimate->num_inliers < static_cast<int>(0.5 * correspondences.size())) {
      const auto ransac =
          EstimateGeneralizedAbsolutePose(options.ransac, body_from_cam_, correspondences);
      if (ransac && (!estimate || ransac->num_inliers > estimate->num_inliers)) estimate = ransac;
    }
  }
  result->matches = static_cast<int>(matches.size());
  result->inliers = estimate ? estimate->num_inliers : 0;
  if (!estimate || estimate->num_inliers < options.min_inliers) return false;

  // Second pass: a tight search around the estimate finds more points.
  match.search_radius_px = options.fine_search_radius_px;
  matches = MatchByProjection(match, rig_, estimate->world_from_body, features, queries);
  correspondences = ToCorrespondences(matches, features, queries);
  const auto refined = RefineGeneralizedAbsolutePose(options.refinement, body_from_cam_,
                                                     correspondences, estimate->world_from_body);
  if (!refined || refined->num_inliers < options.min_inliers) return false;

  *pose = refined->world_from_body;
  result->matches = static_cast<int>(matches.size());
  result->inliers = refined->num_inliers;
  result->inliers_per_camera.assign(rig_.size(), 0);
  associations->assign(rig_.size(), {});
  for (size_t c = 0; c < rig_.size(); ++c) {
    (*associations)[c].assign(features.cameras[c].size(), kNoMapPoint);
  }
  std::lock_guard<std::mutex> lock(map_mutex_);
  for (size_t i = 0; i < matches.size(); ++i) {
    const ProjectionMatch& m = matches[i];
    const MapPointId id = query_ids[static_cast<size_t>(m.query_index)];
    if (!map_.HasPoint(id)) continue;  // culled by mapping meanwhile
    map_.IncreaseVisible(id);
    if (!refined->inlier_mask[i]) continue;
    map_.IncreaseFound(id);
    (*associations)[static_cast<size_t>(m.camera)][static_cast<size_t>(m.keypoint)] = id;
    ++result->inliers_per_camera[static_cast<size_t>(m.camera)];
  }
  return true;
}

bool SlamSystem::Relocalize(const MultiFrameFeatures& features, Rigid3d* pose) {
  const TrackingOptions& options = options_.tracking;
  std::vector<KeyframeId> candidates;
  {
    std::lock_guard<std::mutex> lock(map_mutex_);
    for (auto it = map_.keyframes().rbegin();
         it != map_.keyframes().rend() &&
         static_cast<int>(candidates.size()) < options.relocalization_keyframes;
         ++it) {
      candidates.push_back(it->first);
    }
  }
  DescriptorMatchOptions match;
  match.max_distance = options.match.max_distance;
  match.max_ratio = 0.75;
  std::optional<AbsolutePoseResult> best;
  for (const KeyframeId id : candidates) {
    std::vector<BearingPointCorrespondence> correspondences;
    {
      std::lock_guard<std::mutex> lock(map_mutex_);
      if (!map_.HasKeyframe(id)) continue;
      const Keyframe& keyframe = map_.keyframe(id);
      for (size_t c = 0; c < rig_.size(); ++c) {
        const CameraFeatures& current = features.cameras[c];
        const CameraFeatures& reference = keyframe.features.cameras[c];
        if (current.size() == 0 || reference.size() == 0) continue;
        for (const FeatureMatch& m : MatchDescriptors(match, current, reference)) {
          const MapPointId point =
              keyframe.point_ids[c][static_cast<size_t>(m.index_b)];
          if (point == kNoMapPoint) continue;
          correspondences.push_back({static_cast<int>(c),
                                     current.bearings[static_cast<size_t>(m.index_a)],
                                     map_.point(point).position_world});
        }
      }
    }
    if (static_cast<int>(correspondences.size()) < options.relocalization_min_inliers) continue;
    const auto estimate =
        EstimateGeneralizedAbsolutePose(options.ransac, body_from_cam_, correspondences);
    if (estimate && estimate->num_inliers >= options.relocalization_min_inliers &&
        (!best || estimate->num_inliers > best->num_inliers)) {
      best = estimate;
    }
  }
  if (!best) return false;
  *pose = best->world_from_body;
  return true;
}

bool SlamSystem::NeedKeyframe(const Rigid3d& pose, int tracked_points,
                              int64_t frame_index) const {
  const KeyframeOptions& options = options_.keyframes;
  const int64_t since = frame_index - last_keyframe_index_;
  if (since < options.min_frames) return false;
  if (since >= options.max_frames) return true;
  Rigid3d last;
  {
    std::lock_guard<std::mutex> lock(map_mutex_);
    last = map_.keyframe(reference_keyframe_).world_from_body;
  }
  const Rigid3d motion = last.Inverse() * pose;
  if (motion.translation.norm() >= options.max_distance_m) return true;
  if (RotationAngleDeg(motion.rotation) >= options.max_rotation_deg) return true;
  return tracked_points < options.min_tracked_ratio * reference_tracked_points_;
}

KeyframeId SlamSystem::InsertKeyframe(const MultiFrame& frame, const Rigid3d& pose,
                                      MultiFrameFeatures features,
                                      const std::vector<std::vector<MapPointId>>& associations) {
  KeyframeId id = 0;
  {
    std::lock_guard<std::mutex> lock(map_mutex_);
    id = map_.AddKeyframe(frame.timestamp_ns, pose, std::move(features));
    for (size_t c = 0; c < associations.size(); ++c) {
      std::set<MapPointId> seen;  // one observation per point and camera
      for (size_t k = 0; k < associations[c].size(); ++k) {
        const MapPointId point = associations[c][k];
        if (point == kNoMapPoint || !map_.HasPoint(point) || !seen.insert(point).second) continue;
        map_.AddObservation(point, id, static_cast<int>(c), static_cast<int>(k));
      }
    }
  }
  RecordKeyframeSource(id, frame);
  reference_keyframe_ = id;
  last_keyframe_index_ = static_cast<int64_t>(frame.index);
  reference_tracked_points_ = 0;
  if (options_.mapping.async) {
    {
      ScopedStage wait(&timer_, "wait_for_mapping");
      WaitForMapping(static_cast<size_t>(options_.mapping.max_queued_keyframes) - 1, false);
    }
    {
      std::lock_guard<std::mutex> lock(queue_mutex_);
      queue_.push_back(id);
    }
    queue_cv_.notify_one();
  } else {
    ProcessKeyframe(id, false);
  }
  return id;
}

void SlamSystem::ProcessKeyframe(KeyframeId id, bool more_pending) {
  const MappingOptions& options = options_.mapping;
  int fused = 0;
  int created = 0;
  int outliers = 0;
  size_t culled = 0;
  if (options.object_aided_matching) {
    ScopedStage stage(&timer_, "object_tags");
    TagKeyframeObjects(id);
  }
  {
    ScopedStage stage(&timer_, "map_points");
    std::vector<ViewPairTask> tasks;
    {
      std::lock_guard<std::mutex> lock(map_mutex_);
      if (!map_.HasKeyframe(id)) return;
      for (const auto& camera_ids : map_.keyframe(id).point_ids) {
        for (const MapPointId point : camera_ids) {
          if (point != kNoMapPoint && map_.HasPoint(point)) {
            map_.UpdatePointDescriptor(point);
            map_.UpdatePointNormal(point);
          }
        }
      }
      fused = FuseNeighbourPoints(options, rig_, id, &map_);
      tasks = PlanTriangulation(options, overlapping_pairs_, id, options.intra_frame_triangulation,
                                true, map_, options.object_aided_matching ? &tagger_ : nullptr);
    }
    // Matching and triangulation read only keyframe features (immutable)
    // and the copies in the tasks: tracking goes on meanwhile.
    const std::vector<PointCandidate> candidates =
        MatchAndTriangulate(options, body_from_cam_, tasks);
    std::lock_guard<std::mutex> lock(map_mutex_);
    created = AddTriangulatedPoints(candidates, &map_);
  }
  // Local BA waits while more keyframes are queued (they extend its
  // window), but not for ever: under fast motion one always is.
  ++keyframes_since_ba_;
  if (!more_pending || keyframes_since_ba_ >= options.max_keyframes_without_ba) {
    keyframes_since_ba_ = 0;
    ScopedStage stage(&timer_, "local_ba");
    std::optional<LocalBundle> bundle;
    {
      std::lock_guard<std::mutex> lock(map_mutex_);
      if (map_.keyframes().size() >= 2) {
        bundle = BuildLocalBundle(map_, id, options.local_ba_keyframes,
                                  map_.keyframes().begin()->first);
      }
    }
    if (bundle) {
      // Solved without the map lock: only this stage moves poses and points.
      const BundleAdjustmentSummary summary =
          BundleAdjust(options.bundle_adjustment, &bundle->data);
      std::lock_guard<std::mutex> lock(map_mutex_);
      outliers = ApplyLocalBundle(*bundle, summary, &map_);
    }
  }
  {
    ScopedStage stage(&timer_, "cull_points");
    std::lock_guard<std::mutex> lock(map_mutex_);
    culled = map_.CullPoints(options.culling, id).size();
  }
  spdlog::debug("keyframe {}: {} fused, {} new points, {} outlier observations, {} culled", id,
                fused, created, outliers, culled);
}

void SlamSystem::MappingLoop() {
  while (true) {
    KeyframeId id = 0;
    bool more = false;
    {
      std::unique_lock<std::mutex> lock(queue_mutex_);
      queue_cv_.wait(lock, [this] { return stop_ || !queue_.empty(); });
      if (queue_.empty()) return;  // stopping
      id = queue_.front();
      queue_.pop_front();
      more = !queue_.empty();
      mapping_busy_ = true;
    }
    idle_cv_.notify_all();  // a tracker waiting for room in the queue
    try {
      ProcessKeyframe(id, more);
    } catch (const std::exception& error) {
      spdlog::error("mapping keyframe {}: {}", id, error.what());
    }
    {
      std::lock_guard<std::mutex> lock(queue_mutex_);
      mapping_busy_ = false;
    }
    idle_cv_.notify_all();
  }
}

void SlamSystem::WaitForMapping(size_t max_queued, bool idle) {
  if (!options_.mapping.async) return;
  std::unique_lock<std::mutex> lock(queue_mutex_);
  idle_cv_.wait(lock, [&] { return queue_.size() <= max_queued && (!idle || !mapping_busy_); });
}

bool SlamSystem::MappingPending() {
  if (!options_.mapping.async) return false;
  std::lock_guard<std::mutex> lock(queue_mutex_);
  return !queue_.empty() || mapping_busy_;
}

void SlamSystem::Finish() { WaitForMapping(0, true); }

std::vector<LostInterval> SlamSystem::LostIntervals() const {
  std::vector<LostInterval> intervals;
  bool seen_tracking = false;
  for (const FrameResult& result : results_) {
    if (result.state == TrackingState::kTracking) {
      seen_tracking = true;
      if (!intervals.empty() && !intervals.back().recovered) intervals.back().recovered = true;
      continue;
    }
    if (result.state != TrackingState::kLost || !seen_tracking) continue;
    if (intervals.empty() || intervals.back().recovered) {
      intervals.push_back({result.frame, result.frame, result.timestamp_ns, result.timestamp_ns, 0,
                           false});
    }
    LostInterval& interval = intervals.back();
    interval.last_frame = result.frame;
    interval.last_timestamp_ns = result.timestamp_ns;
    ++interval.frames;
  }
  return intervals;
}

void SlamSystem::RecordKeyframeSource(KeyframeId id, const MultiFrame& frame) {
  std::lock_guard<std::mutex> lock(source_mutex_);
  keyframe_frames_[id] = frame.frame;
  keyframe_indices_[id] = frame.index;
  if (frame.perception) keyframe_perception_[id] = *frame.perception;
}

void SlamSystem::SetKeyframePerception(KeyframeId id, FramePerception perception) {
  std::lock_guard<std::mutex> lock(source_mutex_);
  if (keyframe_frames_.count(id) == 0) return;
  keyframe_perception_[id] = std::move(perception);
}

std::string SlamSystem::PerceptionEmbeddingModel() const {
  std::lock_guard<std::mutex> lock(source_mutex_);
  std::string model;
  const FramePerception* first_other = nullptr;
  size_t others = 0;
  for (const auto& [id, perception] : keyframe_perception_) {
    if (perception.embedding_model.empty()) continue;
    if (model.empty()) model = perception.embedding_model;
    if (perception.embedding_model == model) continue;
    if (others++ == 0) first_other = &perception;
  }
  if (first_other != nullptr) {
    spdlog::warn("{} keyframe(s) name another embedding model than '{}' (first: frame {}, '{}')",
                 others, model, first_other->frame, first_other->embedding_model);
  }
  return model;
}

size_t SlamSystem::keyframes_with_perception() const {
  std::lock_guard<std::mutex> lock(source_mutex_);
  return keyframe_perception_.size();
}

bool SlamSystem::HasKeyframePerception(KeyframeId id) const {
  std::lock_guard<std::mutex> lock(source_mutex_);
  return keyframe_perception_.count(id) != 0;
}

void SlamSystem::TagKeyframeObjects(KeyframeId id) {
  std::optional<FramePerception> perception;
  std::optional<size_t> index;
  {
    std::lock_guard<std::mutex> lock(source_mutex_);
    if (const auto found = keyframe_perception_.find(id); found != keyframe_perception_.end()) {
      perception = found->second;
    } else if (const auto listed = keyframe_indices_.find(id); listed != keyframe_indices_.end()) {
      index = listed->second;
    }
  }
  if (!perception && index && perception_source_) {
    try {
      perception = perception_source_(*index);
    } catch (const std::exception& error) {
      spdlog::warn("keyframe {}: perception not read for object-aided matching: {}", id,
                   error.what());
    }
    if (perception) {
      std::lock_guard<std::mutex> lock(source_mutex_);
      keyframe_perception_.emplace(id, *perception);
    }
  }
  if (!perception) return;
  // Keyframe features never change once the keyframe exists: tag them
  // without the map lock, then store the tags under it.
  const MultiFrameFeatures* features = nullptr;
  {
    std::lock_guard<std::mutex> lock(map_mutex_);
    if (!map_.HasKeyframe(id)) return;
    features = &map_.keyframe(id).features;
  }
  std::vector<std::vector<int32_t>> keys = tagger_.TagKeypoints(*perception, *features);
  std::lock_guard<std::mutex> lock(map_mutex_);
  if (!map_.HasKeyframe(id)) return;
  map_.SetObjectKeys(id, std::move(keys));
  ++object_tagged_keyframes_;
}

objects::ObjectMapperOptions ObjectOptionsForRig(const objects::ObjectMapperOptions& options,
                                                 const Rig& rig) {
  objects::ObjectMapperOptions resolved = options;
  if (!resolved.body_up) resolved.body_up = rig.body_up();
  return resolved;
}

objects::ObjectMapper SlamSystem::MapObjects(const objects::ObjectMapperOptions& options,
                                             StageTimer* timer) const {
  using Clock = std::chrono::steady_clock;
  const auto seconds_since = [](Clock::time_point start) {
    return std::chrono::duration<double>(Clock::now() - start).count();
  };
  const Clock::time_point start = Clock::now();
  const objects::ObjectMapperOptions resolved = ObjectOptionsForRig(options, rig_);
  const Eigen::Vector3d up = resolved.BodyUp();
  spdlog::info("objects: body up [{:.3g}, {:.3g}, {:.3g}] ({})", up.x(), up.y(), up.z(),
               options.body_up  ? "run config"
               : rig_.body_up() ? "rig"
                                : "default");
  objects::ObjectMapper mapper(resolved);
  std::lock_guard<std::mutex> lock(map_mutex_);
  if ((resolved.ground_support || resolved.use_aspect_priors) && resolved.body_height_m <= 0.0) {
    std::vector<Rigid3d> poses;
    for (const auto& [id, keyframe] : map_.keyframes()) poses.push_back(keyframe.world_from_body);
    std::vector<Eigen::Vector3d> points;
    for (const auto& [id, point] : map_.points()) points.push_back(point.position_world);
    if (const std::optional<double> height =
            objects::EstimateBodyHeight(poses, points, resolved.BodyUp())) {
      spdlog::info("objects: body {:.2f} m above the ground (from {} map points)", *height,
                   points.size());
      mapper.SetBodyHeight(*height);
      // (The aspect priors need the height alone: the local ground grid
      // only for ground support.)
      if (resolved.ground_support) mapper.SetGroundPoints(std::move(points));
    } else {
      spdlog::info(
          "objects: ground not found under the keyframes along the body's up; no ground support "
          "and no aspect priors");
    }
  }
  const double ground_s = seconds_since(start);
  double points_s = 0.0;
  double keyframes_s = 0.0;
  std::vector<const Keyframe*> ordered;
  for (const auto& [id, perception] : keyframe_perception_) {
    if (map_.HasKeyframe(id)) ordered.push_back(&map_.keyframe(id));
  }
  std::stable_sort(ordered.begin(), ordered.end(), [](const Keyframe* a, const Keyframe* b) {
    return a->timestamp_ns < b->timestamp_ns;
  });
  for (const Keyframe* keyframe : ordered) {
    const Clock::time_point keyframe_start = Clock::now();
    const FramePerception& perception = keyframe_perception_.at(keyframe->id);
    std::vector<CameraPerception> cameras(rig_.size());
    objects::PointsInDetections points(rig_.size());
    for (size_t c = 0; c < rig_.size(); ++c) {
      cameras[c].camera_index = static_cast<int>(c);
      if (const CameraPerception* found = perception.FindCamera(static_cast<int>(c))) {
        cameras[c] = *found;
        cameras[c].camera_index = static_cast<int>(c);
      }
      const CameraFeatures& features = keyframe->features.cameras[c];
      for (const Detection& detection : cameras[c].detections) {
        const DetectionRegion region(detection);
        objects::DetectionPoints inside;
        for (size_t k = 0; k < features.size(); ++k) {
          const MapPointId point = keyframe->point_ids[c][k];
          if (point == kNoMapPoint || !map_.HasPoint(point)) continue;
          if (!region.Contains(features.keypoints[k].pt)) continue;
          inside.ids.push_back(static_cast<int64_t>(point));
          inside.positions.push_back(map_.point(point).position_world);
        }
        points[c].push_back(std::move(inside));
      }
    }
    const double keyframe_points_s = seconds_since(keyframe_start);
    points_s += keyframe_points_s;
    const Clock::time_point add_start = Clock::now();
    mapper.AddKeyframe(static_cast<int64_t>(keyframe->id), keyframe->timestamp_ns,
                       keyframe->world_from_body, rig_, cameras, &points);
    const double add_s = seconds_since(add_start);
    keyframes_s += add_s;
    if (timer != nullptr) {
      timer->Record("objects_points", 1e3 * keyframe_points_s);
      timer->Record("objects_keyframe", 1e3 * add_s);
    }
  }
  const Clock::time_point optimize_start = Clock::now();
  const objects::OptimizeReport optimized = mapper.Optimize();
  mapper.Prune(/*final=*/true);
  if (timer != nullptr) {
    timer->Record("objects_ground", 1e3 * ground_s);
    timer->Record("objects_optimize", 1e3 * seconds_since(optimize_start));
  }
  spdlog::debug(
      "objects: ground {:.2f} s, points in detections {:.2f} s, association and incremental "
      "estimation {:.2f} s ({} keyframes), final optimization {:.2f} s",
      ground_s, points_s, keyframes_s, ordered.size(), seconds_since(optimize_start));
  spdlog::debug(
      "objects: final optimization: {} fragments ({} gathered into {} new objects), {} "
      "degenerate estimates removed, {} duplicate pairs merged",
      optimized.fragments, optimized.gathered_fragments, optimized.gathered_objects,
      optimized.degenerate_removed, optimized.merges);
  return mapper;
}

Trajectory SlamSystem::FrameTrajectory() const {
  Trajectory trajectory;
  trajectory.source = "mcoo run";
  std::lock_guard<std::mutex> lock(map_mutex_);
  for (const FrameRecord& record : frame_records_) {
    if (!map_.HasKeyframe(record.reference)) continue;
    trajectory.poses.push_back(
        {record.timestamp_ns,
         map_.keyframe(record.reference).world_from_body * record.reference_from_body});
  }
  SortByTime(&trajectory);
  return trajectory;
}

Trajectory SlamSystem::KeyframeTrajectory() const {
  Trajectory trajectory;
  trajectory.source = "mcoo run (keyframes)";
  std::lock_guard<std::mutex> lock(map_mutex_);
  for (const auto& [id, keyframe] : map_.keyframes()) {
    trajectory.poses.push_back({keyframe.timestamp_ns, keyframe.world_from_body});
  }
  SortByTime(&trajectory);
  return trajectory;
}

}  // namespace mcoo
