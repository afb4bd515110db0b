#pragma once

// Accuracy of a SLAM run against the ground truth a sequence carries
// (groundtruth.tum, EuRoC's state estimate, KITTI poses.txt).

#include <optional>

#include <nlohmann/json_fwd.hpp>

#include "graph/trajectory/trajectory_io.h"
#include "slam/eval/trajectory_eval.h"
#include "slam/sequence/sequence.h"

namespace mcoo {

// The sequence's ground-truth trajectory (world_from_body), or nullopt when
// it has none. Throws InputError for a malformed file.
std::optional<Trajectory> ReadSequenceGroundTruth(const SequenceReader& reader);

struct RunAccuracy {
  AlignmentMode alignment = AlignmentMode::kSe3;  // of the reported ATE
  size_t associated = 0;                          // estimated poses matched to ground truth
  double ate_rmse_m = 0.0;
  double ate_max_m = 0.0;
  double path_length_m = 0.0;
  double ate_percent_of_path = 0.0;
  // |s - 1| of the best similarity alignment: the metric scale error.
  double scale_error = 0.0;
  double rpe_rmse_m = 0.0;  // per-frame relative translation error

  nlohmann::json ToJson() const;
};

// ATE with SE(3) alignment (or Sim(3) when `metric` is false: monocular
// runs have no scale) and the scale error of the Sim(3) fit.
RunAccuracy EvaluateRun(const Trajectory& ground_truth, const Trajectory& estimate, bool metric);

}  // namespace mcoo
