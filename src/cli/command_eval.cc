// `mcoo eval`: measures results against ground truth. Each kind of evaluation
// is a sub-subcommand (`mcoo eval traj`, ...) registered by its own function
// below; a new one (e.g. `eval objects`) adds a RegisterEvalXCommand function
// and one call in RegisterEvalCommand.

#include <cstdio>
#include <memory>
#include <optional>
#include <ostream>
#include <sstream>
#include <string>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "cli/app.h"
#include "graph/trajectory/trajectory_io.h"
#include "graph/util/error.h"
#include "graph/util/string_util.h"
#include "slam/eval/trajectory_eval.h"

namespace mcoo::cli {
namespace {

// Raw flag values of `mcoo eval traj`; numbers are parsed in the callback so
// that bad values get messages naming the flag.
struct EvalTrajFlags {
  std::string gt_path;
  std::string est_path;
  std::string align = "se3";
  std::string max_dt = "0.02";
  std::string format = "auto";
  std::string gt_format;
  std::string est_format;
  std::string gt_times;
  std::string est_times;
  std::string rpe_delta = "1";
  std::string rpe_distance = "0";
  std::string align_first = "0";
};

double ParsePositiveDouble(const std::string& text, const std::string& flag, bool allow_zero,
                           const std::string& unit) {
  const std::optional<double> value = ParseDouble(text);
  if (!value || *value < 0.0 || (!allow_zero && *value == 0.0)) {
    ThrowInputError(flag, "must be a finite number of " + unit + (allow_zero ? " >= 0" : " > 0") +
                              ", got '" + text + "'");
  }
  return *value;
}

int ParseCount(const std::string& text, const std::string& flag, int minimum,
               const std::string& constraint) {
  const std::optional<long long> value = ParseInt(text);
  if (!value || *value < minimum || *value > 1'000'000'000) {
    ThrowInputError(flag, "must be " + constraint + ", got '" + text + "'");
  }
  return static_cast<int>(*value);
}

TrajectoryEvalOptions MakeEvalOptions(const EvalTrajFlags& flags) {
  TrajectoryEvalOptions options;
  options.alignment = ParseAlignmentMode(flags.align, "--align");
  options.max_dt_s = ParsePositiveDouble(flags.max_dt, "--max-dt", false, "seconds");
  options.rpe_delta_frames = ParseCount(flags.rpe_delta, "--rpe-delta", 1, "an integer >= 1");
  options.rpe_distance_m =
      ParsePositiveDouble(flags.rpe_distance, "--rpe-distance", true, "metres");
  options.align_first_n =
      ParseCount(flags.align_first, "--align-first", 0, "0 (all poses) or an integer >= 3");
  if (options.align_first_n != 0 && options.align_first_n < 3) {
    ThrowInputError("--align-first",
                    "must be 0 (all poses) or an integer >= 3, got '" + flags.align_first + "'");
  }
  options.Check();
  return options;
}

Trajectory ReadSide(const std::string& path, const std::string& side_format,
                    const std::string& side_flag, const EvalTrajFlags& flags,
                    const std::string& times_path) {
  TrajectoryReadOptions read_options;
  read_options.format = side_format.empty() ? ParseTrajectoryFormat(flags.format, "--format")
                                            : ParseTrajectoryFormat(side_format, side_flag);
  read_options.times_path = times_path;
  return ReadTrajectory(path, read_options);
}

void PrintStatsRow(std::ostream& out, const std::string& label, const ErrorStats& stats) {
  char buffer[256];
  std::snprintf(buffer, sizeof(buffer), "%-20s %10.6f %10.6f %10.6f %10.6f %10.6f %10.6f %7zu\n",
                label.c_str(), stats.rmse, stats.mean, stats.median, stats.std_dev, stats.min,
                stats.max, stats.count);
  out << buffer;
}

void PrintHuman(std::ostream& out, const TrajectoryEvaluation& result) {
  const auto describe = [](const TrajectorySummary& summary) {
    return summary.source + " (" + TrajectoryFormatName(summary.format) + ", " +
           std::to_string(summary.poses) + " poses" +
           (summary.has_timestamps ? "" : ", no timestamps") + ")";
  };
  const Sim3d& alignment = result.alignment;
  const double angle_deg = RotationAngle(alignment.rotation) * 180.0 / 3.14159265358979323846;
  out << "ground truth  " << describe(result.gt) << "\n";
  out << "estimate      " << describe(result.est) << "\n";
  if (result.association.by_index) {
    out << "association   by index: " << result.association.pairs.size() << " pairs\n";
  } else {
    out << "association   by timestamp, max dt " << result.options.max_dt_s
        << " s: " << result.association.pairs.size() << " pairs, max |dt| "
        << Fixed(result.association.max_abs_dt_s, 6) << " s\n";
  }
  out << "alignment     " << AlignmentModeName(result.options.alignment);
  if (result.options.alignment != AlignmentMode::kNone) {
    out << " on " << result.alignment_pairs << " pairs: scale " << Fixed(alignment.scale, 6)
        << ", rotation " << Fixed(angle_deg, 3) << " deg, translation ["
        << Fixed(alignment.translation.x(), 4) << ", " << Fixed(alignment.translation.y(), 4)
        << ", " << Fixed(alignment.translation.z(), 4) << "] m";
  }
  out << "\n";
  out << "path length   " << Fixed(result.path_length_m, 3) << " m";
  if (const std::optional<double> percent = result.AtePercentOfPath()) {
    out << " (ATE rmse " << Fixed(*percent, 3) << "% of it)";
  }
  out << "\n\n";

  char header[256];
  std::snprintf(header, sizeof(header), "%-20s %10s %10s %10s %10s %10s %10s %7s\n", "metric",
                "rmse", "mean", "median", "std", "min", "max", "count");
  out << header;
  PrintStatsRow(out, "ATE (m)", result.ate);
  const int delta = result.options.rpe_delta_frames;
  const std::string frames = "RPE " + std::to_string(delta) + (delta == 1 ? " frame" : " frames");
  PrintStatsRow(out, frames + " (m)", result.rpe_frames.translation_m);
  PrintStatsRow(out, frames + " (deg)", result.rpe_frames.rotation_deg);
  if (result.rpe_distance) {
    std::ostringstream distance;
    distance << "RPE " << result.options.rpe_distance_m << " m";
    PrintStatsRow(out, distance.str() + " (m)", result.rpe_distance->translation_m);
    PrintStatsRow(out, distance.str() + " (deg)", result.rpe_distance->rotation_deg);
    out << "drift over " << result.options.rpe_distance_m
        << " m: " << Fixed(result.rpe_distance->translation_drift_percent, 3) << " % translation, "
        << Fixed(result.rpe_distance->rotation_drift_deg_per_m, 5) << " deg/m rotation\n";
  }
}

void RegisterEvalTrajCommand(CLI::App* eval, CommandContext& context) {
  auto flags = std::make_shared<EvalTrajFlags>();
  CLI::App* command =
      eval->add_subcommand("traj", "Compare an estimated trajectory with ground truth (ATE, RPE)");
  AddCommonFlags(command, &context);
  command->add_option("--gt", flags->gt_path, "Ground-truth trajectory file")->required();
  command->add_option("--est", flags->est_path, "Estimated trajectory file")->required();
  command->add_option("--align", flags->align, "Alignment: se3, sim3 or none")
      ->capture_default_str();
  command
      ->add_option("--max-dt", flags->max_dt,
                   "Largest time difference (s) for two poses to be associated")
      ->capture_default_str();
  command->add_option("--format", flags->format, "Format of both files: auto, tum, kitti or euroc")
      ->capture_default_str();
  command->add_option("--gt-format", flags->gt_format, "Format of --gt (overrides --format)");
  command->add_option("--est-format", flags->est_format, "Format of --est (overrides --format)");
  command->add_option("--gt-times", flags->gt_times,
                      "Times file (s, one per line) for a KITTI --gt");
  command->add_option("--est-times", flags->est_times,
                      "Times file (s, one per line) for a KITTI --est");
  command->add_option("--rpe-delta", flags->rpe_delta, "RPE step in frames")->capture_default_str();
  command
      ->add_option("--rpe-distance", flags->rpe_distance,
                   "Also compute RPE over segments of this ground-truth path length (m); "
                   "0: off")
      ->capture_default_str();
  command
      ->add_option("--align-first", flags->align_first,
                   "Fit the alignment on the first N associated poses only (0: all)")
      ->capture_default_str();

  command->callback([flags, &context]() {
    const TrajectoryEvalOptions options = MakeEvalOptions(*flags);
    const Trajectory gt =
        ReadSide(flags->gt_path, flags->gt_format, "--gt-format", *flags, flags->gt_times);
    const Trajectory est =
        ReadSide(flags->est_path, flags->est_format, "--est-format", *flags, flags->est_times);
    const TrajectoryEvaluation result = EvaluateTrajectory(gt, est, options);
    if (context.json) {
      context.PrintJson(result.ToJson());
    } else {
      PrintHuman(context.Out(), result);
    }
  });
}

}  // namespace

void RegisterEvalCommand(CLI::App& app, CommandContext& context) {
  CLI::App* eval = app.add_subcommand("eval", "Evaluate results against ground truth");
  AddCommonFlags(eval, &context);
  eval->require_subcommand(1);
  RegisterEvalTrajCommand(eval, context);
}

}  // namespace mcoo::cli
