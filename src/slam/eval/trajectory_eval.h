#pragma once

#include <cstddef>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "graph/geometry/rigid3.h"
#include "graph/trajectory/trajectory_io.h"

namespace mcoo {

// How the estimate is aligned to the ground truth before computing errors.
enum class AlignmentMode {
  kNone,  // compare as given
  kSe3,   // best rotation + translation (Umeyama, scale fixed to 1)
  kSim3,  // best rotation + translation + scale (Umeyama), for monocular runs
};

// "none", "se3", "sim3".
std::string AlignmentModeName(AlignmentMode mode);

// Parses an alignment name (case-insensitive); throws InputError naming
// `what` (e.g. "--align") otherwise.
AlignmentMode ParseAlignmentMode(std::string_view name, const std::string& what);

// One matched (ground truth, estimate) pose pair.
struct AssociatedPair {
  size_t gt_index = 0;
  size_t est_index = 0;
  TimestampNs dt_ns = 0;  // est time - gt time (0 when matched by index)
};

// The result of matching poses of two trajectories.
struct Association {
  // Matched pairs in increasing ground-truth (and estimate) order.
  std::vector<AssociatedPair> pairs;
  // True when matched by index because a side has no timestamps.
  bool by_index = false;
  // The largest |dt| among the pairs, in seconds.
  double max_abs_dt_s = 0.0;
};

// Matches poses. With timestamps on both sides: candidates are pairs with
// |t_gt - t_est| <= max_dt_s, taken greedily by smallest |dt| so that every
// pose is used at most once (as the TUM benchmark's associate.py does).
// Otherwise pose i matches pose i for i < min(sizes). max_dt_s must be > 0.
Association AssociateTrajectories(const Trajectory& gt, const Trajectory& est, double max_dt_s);

// Umeyama (1991) least-squares similarity target ~ scale * R * source + t.
// With `with_scale` false the scale is fixed to 1. Throws InputError when
// there are fewer than 3 points or the source points are degenerate
// (coincident or collinear), so the rotation is not determined.
Sim3d UmeyamaAlignment(const std::vector<Eigen::Vector3d>& source,
                       const std::vector<Eigen::Vector3d>& target, bool with_scale);

// Summary statistics of a list of non-negative errors.
struct ErrorStats {
  double rmse = 0.0;
  double mean = 0.0;
  double median = 0.0;   // mean of the middle two for an even count
  double std_dev = 0.0;  // population standard deviation (like numpy.std)
  double min = 0.0;
  double max = 0.0;
  size_t count = 0;

  // {"rmse", "mean", "median", "std", "min", "max", <count_key>}.
  nlohmann::json ToJson(const std::string& count_key = "count") const;
};

// Stats of `values` (all zero with count 0 when empty).
ErrorStats ComputeErrorStats(std::vector<double> values);

// Relative pose errors over a set of pose pairs (i, j):
// E = (Q_i^-1 Q_j)^-1 (P_i^-1 P_j), with Q the ground truth and P the aligned
// estimate, as in evo's RPE.
struct RpeResult {
  ErrorStats translation_m;  // |translation of E|
  ErrorStats rotation_deg;   // rotation angle of E
  // Per-distance RPE only: mean of |t(E)| / segment length * 100 and of
  // angle(E) / segment length (the KITTI devkit's numbers).
  double translation_drift_percent = 0.0;
  double rotation_drift_deg_per_m = 0.0;
};

// Options of EvaluateTrajectory.
struct TrajectoryEvalOptions {
  // Largest |t_gt - t_est| in seconds for two poses to be associated. Must be
  // finite and > 0.
  double max_dt_s = 0.02;
  // How to align the estimate to the ground truth.
  AlignmentMode alignment = AlignmentMode::kSe3;
  // Align on the first N associated pairs only (0: all). Must be 0 or >= 3.
  int align_first_n = 0;
  // Per-frame RPE: pairs (k, k + delta) of associated poses. Must be >= 1.
  int rpe_delta_frames = 1;
  // Per-distance RPE: from every associated pose to the first one at least
  // this far along the ground-truth path, in metres (0: off). Must be finite
  // and >= 0.
  double rpe_distance_m = 0.0;

  // Throws InputError naming the violated constraint.
  void Check() const;
};

// What was evaluated, for reports.
struct TrajectorySummary {
  std::string source;
  TrajectoryFormat format = TrajectoryFormat::kAuto;
  size_t poses = 0;
  bool has_timestamps = false;
};

// Everything EvaluateTrajectory computes.
struct TrajectoryEvaluation {
  TrajectoryEvalOptions options;
  TrajectorySummary gt;
  TrajectorySummary est;
  Association association;
  // gt_from_est: applied to estimate poses before computing errors.
  Sim3d alignment;
  // The number of pairs the alignment was fitted on.
  size_t alignment_pairs = 0;
  // Absolute trajectory error: |t_gt - t_aligned_est| per pair, in metres.
  ErrorStats ate;
  std::vector<double> ate_errors_m;
  RpeResult rpe_frames;
  std::optional<RpeResult> rpe_distance;
  // Ground-truth path length over the associated poses, in metres.
  double path_length_m = 0.0;

  // ATE RMSE as a percentage of the path length (nullopt for a zero path).
  std::optional<double> AtePercentOfPath() const;

  // The JSON document documented in docs/evaluation.md.
  nlohmann::json ToJson() const;
};

// Associates, aligns and measures `est` against `gt`. Throws InputError when
// too few poses associate for the alignment or the RPE deltas, or when the
// alignment is degenerate.
TrajectoryEvaluation EvaluateTrajectory(const Trajectory& gt, const Trajectory& est,
                                        const TrajectoryEvalOptions& options = {});

}  // namespace mcoo
