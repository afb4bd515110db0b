#pragma once

#include <vector>

#include <Eigen/Core>
#include <opencv2/core/mat.hpp>

#include "graph/geometry/rigid3.h"
#include "slam/geometry/absolute_pose.h"
#include "slam/map/multi_frame_features.h"
#include "slam/rig/rig.h"

namespace mcoo {

// Matching of known 3D points to the keypoints of a multi-frame by projecting
// them with a predicted body pose (tracking against the local map).
struct ProjectionMatchOptions {
  double search_radius_px = 10.0;  // keypoints farther from the predicted pixel are ignored
  int max_distance = 60;           // Hamming distance above which a best match is rejected
  double max_ratio = 0.8;          // best must be below max_ratio * second best in the window
  double border_px = 0.0;          // projections closer than this to the image edge are skipped
  double grid_cell_px = 16.0;      // cell size of the per-camera keypoint grid
  int threads = 1;                 // cameras matched in parallel (1..64); same result

  // Throws InputError naming the field that is out of range.
  void Check() const;
};

// A 3D point to search for: its world position and reference ORB descriptor
// (a CV_8U row of 32 bytes).
struct ProjectionQuery {
  Eigen::Vector3d point_in_world = Eigen::Vector3d::Zero();
  cv::Mat descriptor;
};

// Query `query_index` matched to keypoint `keypoint` of camera `camera`.
struct ProjectionMatch {
  int query_index = 0;
  int camera = 0;
  int keypoint = 0;
  int distance = 0;             // Hamming distance
  double pixel_error_px = 0.0;  // distance between the projection and the keypoint
};

// For every camera of `rig`, projects each query seen from `world_from_body`
// (camera model Project + InImage), searches the keypoints within the radius
// through a grid and keeps the best Hamming match below the threshold that
// passes the ratio test. Each keypoint takes at most one query (the one with
// the smallest Hamming distance, then the smallest pixel error); a query may
// match in several cameras of the rig. Sorted by camera, then keypoint.
// Throws InputError for invalid options, a frame whose camera count differs
// from the rig's, or malformed descriptors.
std::vector<ProjectionMatch> MatchByProjection(const ProjectionMatchOptions& options,
                                               const Rig& rig, const Rigid3d& world_from_body,
                                               const MultiFrameFeatures& frame,
                                               const std::vector<ProjectionQuery>& queries);

// The matches (from MatchByProjection on the same frame and queries) as input
// for EstimateGeneralizedAbsolutePose: the keypoint's bearing in its camera
// and the query's world point.
std::vector<BearingPointCorrespondence> ToCorrespondences(
    const std::vector<ProjectionMatch>& matches, const MultiFrameFeatures& frame,
    const std::vector<ProjectionQuery>& queries);

}  // namespace mcoo
