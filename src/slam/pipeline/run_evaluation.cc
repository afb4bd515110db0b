#include "slam/pipeline/run_evaluation.h"

#include <cmath>

#include <nlohmann/json.hpp>

namespace mcoo {

std::optional<Trajectory> ReadSequenceGroundTruth(const SequenceReader& reader) {
  if (!reader.ground_truth()) return std::nullopt;
  const GroundTruthFile& file = *reader.ground_truth();
  TrajectoryReadOptions options;
  switch (file.format) {
    case GroundTruthFormat::kTum:
      options.format = TrajectoryFormat::kTum;
      break;
    case GroundTruthFormat::kEurocCsv:
      options.format = TrajectoryFormat::kEuroc;
      break;
    case GroundTruthFormat::kKittiPoses:
      options.format = TrajectoryFormat::kKitti;
      options.times_path = (reader.root() / "times.txt").string();
      break;
  }
  return ReadTrajectory(file.path.string(), options);
}

nlohmann::json RunAccuracy::ToJson() const {
  return {{"alignment", std::string(AlignmentModeName(alignment))},
          {"associated", associated},
          {"ate_rmse_m", ate_rmse_m},
          {"ate_max_m", ate_max_m},
          {"path_length_m", path_length_m},
          {"ate_percent_of_path", ate_percent_of_path},
          {"scale_error", scale_error},
          {"rpe_rmse_m", rpe_rmse_m}};
}

RunAccuracy EvaluateRun(const Trajectory& ground_truth, const Trajectory& estimate, bool metric) {
  TrajectoryEvalOptions options;
  options.alignment = metric ? AlignmentMode::kSe3 : AlignmentMode::kSim3;
  const TrajectoryEvaluation evaluation = EvaluateTrajectory(ground_truth, estimate, options);
  RunAccuracy accuracy;
  accuracy.alignment = options.alignment;
  accuracy.associated = evaluation.alignment_pairs;
  accuracy.ate_rmse_m = evaluation.ate.rmse;
  accuracy.ate_max_m = evaluation.ate.max;
  accuracy.path_length_m = evaluation.path_length_m;
  accuracy.ate_percent_of_path = evaluation.AtePercentOfPath().value_or(0.0);
  accuracy.rpe_rmse_m = evaluation.rpe_frames.translation_m.rmse;
  TrajectoryEvalOptions similarity = options;
  similarity.alignment = AlignmentMode::kSim3;
  accuracy.scale_error =
      std::abs(EvaluateTrajectory(ground_truth, estimate, similarity).alignment.scale - 1.0);
  return accuracy;
}

}  // namespace mcoo
