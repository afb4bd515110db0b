#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

#include "graph/geometry/rigid3.h"
#include "slam/geometry/robust_loss.h"

namespace mcoo {

// One observation of a map point in one camera of a keyframe.
struct BundleObservation {
  int keyframe = -1;  // index into BundleAdjustmentData::world_from_body
  int camera = -1;    // index into BundleAdjustmentData::body_from_cam
  int point = -1;     // index into BundleAdjustmentData::points_in_world
  Eigen::Vector3d bearing_in_cam = Eigen::Vector3d::UnitZ();  // unit; any direction
};

// The variables and measurements of a (local) bundle adjustment. Poses and
// points are refined in place; keyframes or points that no observation uses
// are left untouched.
struct BundleAdjustmentData {
  std::vector<Rigid3d> body_from_cam;    // rig extrinsics, held fixed
  std::vector<Rigid3d> world_from_body;  // keyframe poses
  std::vector<bool> fixed_keyframes;     // empty, or one per keyframe: true = held fixed (gauge)
  std::vector<Eigen::Vector3d> points_in_world;  // map points
  std::vector<BundleObservation> observations;
};

struct BundleAdjustmentOptions {
  RobustLoss loss = RobustLoss::kHuber;  // robust loss on the tangent-plane residuals
  double loss_scale_deg = 0.5;           // angular error where the loss starts to down-weight
  int max_iterations = 50;               // Levenberg-Marquardt iterations
  double function_tolerance = 1e-8;      // stop when the relative cost decrease falls below this
  double bearing_sigma_deg = 0.2;  // bearing noise (sigma per tangent axis) for the outlier test
  double outlier_chi2 = 5.991;     // outlier when |r|^2 / sigma^2 exceeds this (2 dof, 95%)
  int num_threads = 1;             // Ceres threads (1 keeps results bit-for-bit repeatable)

  // Throws InputError naming the field that is out of range.
  void Check() const;
};

struct BundleAdjustmentSummary {
  int num_keyframes = 0;        // keyframes in the problem
  int num_fixed_keyframes = 0;  // of which held fixed
  int num_points = 0;           // points in the problem
  int num_observations = 0;     // residual blocks
  double initial_cost = 0.0;    // Ceres cost (0.5 * sum of robustified squared residuals, rad^2)
  double final_cost = 0.0;
  double initial_rms_error_deg = 0.0;  // over all observations, without the robust loss
  double final_rms_error_deg = 0.0;
  int iterations = 0;
  bool converged = false;                 // Ceres reported convergence (not the iteration limit)
  std::vector<int> outlier_observations;  // indices into observations, after optimization

  // One line: sizes, costs, iterations and outliers.
  std::string BriefReport() const;
};

// Local bundle adjustment over keyframe poses (world_from_body) and map
// points with Ceres, rig extrinsics fixed and the keyframes marked in
// fixed_keyframes held fixed (at least one, or the problem has a 7-dof gauge
// freedom that the damping alone resolves). Observations whose residual fails
// the chi2 test after optimization are reported, not removed; an observation
// of a point behind its camera always counts as an outlier. Throws InputError
// for invalid options or indices.
BundleAdjustmentSummary BundleAdjust(const BundleAdjustmentOptions& options,
                                     BundleAdjustmentData* data);

}  // namespace mcoo
