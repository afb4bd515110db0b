#include "slam/matching/projection_matching.h"

#include <algorithm>
#include <limits>
#include <optional>
#include <string>
#include <tuple>

#include "graph/util/error.h"
#include "graph/util/parallel.h"
#include "slam/matching/descriptor_matching.h"
#include "slam/matching/hamming.h"
#include "slam/matching/keypoint_grid.h"

namespace mcoo {

void ProjectionMatchOptions::Check() const {
  if (!(search_radius_px > 0.0)) ThrowInputError("search_radius_px", "must be positive");
  if (max_distance < 0 || max_distance > 8 * kOrbDescriptorBytes) {
    ThrowInputError("max_distance", "must be in [0, 256]");
  }
  if (!(max_ratio > 0.0 && max_ratio <= 1.0)) ThrowInputError("max_ratio", "must be in (0, 1]");
  if (!(border_px >= 0.0)) ThrowInputError("border_px", "must be non-negative");
  if (threads < 1 || threads > 64) ThrowInputError("threads", "must be in [1, 64]");
  if (!(grid_cell_px > 0.0)) ThrowInputError("grid_cell_px", "must be positive");
}

std::vector<ProjectionMatch> MatchByProjection(const ProjectionMatchOptions& options,
                                               const Rig& rig, const Rigid3d& world_from_body,
                                               const MultiFrameFeatures& frame,
                                               const std::vector<ProjectionQuery>& queries) {
  options.Check();
  if (frame.num_cameras() != rig.size()) {
    ThrowInputError("multi-frame", "has " + std::to_string(frame.num_cameras()) +
                                       " cameras, the rig " + std::to_string(rig.size()));
  }
  for (size_t q = 0; q < queries.size(); ++q) {
    CheckOrbDescriptors(queries[q].descriptor, 1, "projection query");
  }
  for (size_t camera = 0; camera < rig.size(); ++camera) {
    const CameraFeatures& features = frame.cameras[camera];
    CheckOrbDescriptors(features.descriptors, static_cast<int>(features.size()), "camera features");
  }
  const Rigid3d body_from_world = world_from_body.Inverse();
  // Each camera is matched on its own (its keypoints keep their best
  // query), so cameras run in parallel and concatenate in camera order.
  std::vector<std::vector<ProjectionMatch>> per_camera(rig.size());
  const auto match_camera = [&](size_t camera) {
    const CameraFeatures& features = frame.cameras[camera];
    if (features.size() == 0) return;
    const CameraModel& model = *rig.camera(camera).model;
    const Rigid3d cam_from_world = rig.camera(camera).body_from_cam.Inverse() * body_from_world;
    const KeypointGrid grid(features.keypoints, model.width(), model.height(),
                            options.grid_cell_px);

    // Per keypoint, the best query so far (index into camera_matches).
    std::vector<int> owner(features.size(), -1);
    std::vector<ProjectionMatch>& camera_matches = per_camera[camera];
    std::vector<int> nearby;
    for (size_t q = 0; q < queries.size(); ++q) {
      const std::optional<Eigen::Vector2d> pixel =
          model.Project(cam_from_world * queries[q].point_in_world);
      if (!pixel || !model.InImage(*pixel, options.border_px)) continue;
      const uint8_t* query_descriptor = queries[q].descriptor.ptr<uint8_t>(0);
      NearestTwo nearest;
      grid.Query(*pixel, options.search_radius_px, &nearby);
      for (const int keypoint : nearby) {
        nearest.Offer(keypoint,
                      HammingDistance(query_descriptor, features.descriptors.ptr<uint8_t>(keypoint)));
      }
      if (!nearest.Passes(options.max_distance, options.max_ratio)) continue;
      const int best_keypoint = nearest.index;
      const int best = nearest.best;
      const cv::Point2f& point = features.keypoints[static_cast<size_t>(best_keypoint)].pt;
      ProjectionMatch match;
      match.query_index = static_cast<int>(q);
      match.camera = static_cast<int>(camera);
      match.keypoint = best_keypoint;
      match.distance = best;
      match.pixel_error_px = (*pixel - Eigen::Vector2d(point.x, point.y)).norm();
      int& slot = owner[static_cast<size_t>(best_keypoint)];
      if (slot < 0) {
        slot = static_cast<int>(camera_matches.size());
        camera_matches.push_back(match);
      } else {
        ProjectionMatch& held = camera_matches[static_cast<size_t>(slot)];
        if (std::tie(match.distance, match.pixel_error_px) <
            std::tie(held.distance, held.pixel_error_px)) {
          held = match;
        }
      }
    }
    std::sort(camera_matches.begin(), camera_matches.end(),
              [](const ProjectionMatch& lhs, const ProjectionMatch& rhs) {
                return lhs.keypoint < rhs.keypoint;
              });
  };
  ParallelFor(rig.size(), static_cast<size_t>(options.threads), match_camera);
  std::vector<ProjectionMatch> matches;
  for (const std::vector<ProjectionMatch>& camera_matches : per_camera) {
    matches.insert(matches.end(), camera_matches.begin(), camera_matches.end());
  }
  return matches;
}

std::vector<BearingPointCorrespondence> ToCorrespondences(
    const std::vector<ProjectionMatch>& matches, const MultiFrameFeatures& frame,
    const std::vector<ProjectionQuery>& queries) {
  std::vector<BearingPointCorrespondence> correspondences;
  correspondences.reserve(matches.size());
  for (const ProjectionMatch& match : matches) {
    const CameraFeatures& features = frame.cameras.at(static_cast<size_t>(match.camera));
    BearingPointCorrespondence correspondence;
    correspondence.camera = match.camera;
    correspondence.bearing_in_cam = features.bearings.at(static_cast<size_t>(match.keypoint));
    correspondence.point_in_world =
        queries.at(static_cast<size_t>(match.query_index)).point_in_world;
    correspondences.push_back(correspondence);
  }
  return correspondences;
}

}  // namespace mcoo
