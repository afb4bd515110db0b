// `mcoo eval`: measures results against ground truth. Each kind of evaluation
// is a sub-subcommand (`mcoo eval traj`, ...) registered by its own function
// below; a new one (e.g. `eval objects`) adds a RegisterEvalXCommand function
// and one call in RegisterEvalCommand.

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <ostream>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "cli/app.h"
#include "graph/store/map_store.h"
#include "graph/trajectory/trajectory_io.h"
#include "graph/util/error.h"
#include "graph/util/string_util.h"
#include "slam/eval/object_eval.h"
#include "slam/eval/trajectory_eval.h"
#include "slam/sequence/sequence.h"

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

// Raw flag values of `mcoo eval objects`.
struct EvalObjectsFlags {
  std::string map;
  std::string gt_path;
  std::string sequence;
  std::string version;
  std::string session;
  std::string max_distance = "2.0";
  std::string iou_samples = "4096";
  std::string min_visible_frames = "1";
  std::string range_bins = "10,20,30,50";
  std::string align = "auto";
  std::string gt_trajectory;
  bool any_class = false;
};

// What the command resolved besides the evaluation, for both outputs.
struct EvalObjectsContext {
  MapVersion version = 0;
  std::string session_name;
  std::vector<GroundTruthObject> gt;
  std::vector<EstimatedObject> estimates;
  std::string sequence;       // "" when there is no perception
  std::string gt_trajectory;  // "" when not aligned
  ObjectMapAlignment alignment;
  std::optional<DetectionTruthSummary> perception;
  size_t detections = 0;
};

// The sequence for the association metrics: --sequence, else the folder of
// objects_gt.json when it is a sequence with a perception/ folder.
std::string FindObjectsSequence(const EvalObjectsFlags& flags) {
  if (!flags.sequence.empty()) return flags.sequence;
  const std::filesystem::path folder = std::filesystem::path(flags.gt_path).parent_path();
  const std::filesystem::path root = folder.empty() ? "." : folder;
  std::error_code error;
  if (std::filesystem::is_directory(root / "perception", error) &&
      DetectSequenceFormat(root).has_value()) {
    return root.string();
  }
  return "";
}

// The ground-truth trajectory for the alignment: --gt-trajectory, else
// groundtruth.tum of the sequence or beside objects_gt.json.
std::string FindGroundTruthTrajectory(const EvalObjectsFlags& flags, const std::string& sequence) {
  if (!flags.gt_trajectory.empty()) return flags.gt_trajectory;
  std::vector<std::filesystem::path> candidates;
  if (!sequence.empty()) candidates.push_back(std::filesystem::path(sequence) / "groundtruth.tum");
  const std::filesystem::path folder = std::filesystem::path(flags.gt_path).parent_path();
  candidates.push_back((folder.empty() ? std::filesystem::path(".") : folder) / "groundtruth.tum");
  std::error_code error;
  for (const std::filesystem::path& candidate : candidates) {
    if (std::filesystem::is_regular_file(candidate, error)) return candidate.string();
  }
  return "";
}

void PrintObjectsHuman(std::ostream& out, const EvalObjectsFlags& flags,
                       const EvalObjectsContext& run, const ObjectEvaluation& result) {
  const auto ratio = [](size_t a, size_t b) {
    return " (" + std::to_string(a) + "/" + std::to_string(b) + ")";
  };
  out << "map           " << flags.map << " (version " << run.version << ", "
      << run.estimates.size() << " objects"
      << (run.session_name.empty() ? "" : ", session " + run.session_name) << ")\n";
  out << "ground truth  " << flags.gt_path << " (" << run.gt.size() << " objects)\n";
  out << "alignment     " << AlignmentModeName(run.alignment.mode);
  if (run.alignment.mode != AlignmentMode::kNone) {
    out << " to " << run.gt_trajectory << " on " << run.alignment.pairs
        << " keyframes: keyframe position rmse " << Fixed(run.alignment.position_rmse_m, 3) << " m";
    if (run.alignment.mode == AlignmentMode::kSim3) {
      out << ", scale " << Fixed(run.alignment.gt_from_map.scale, 4);
    }
  } else {
    out << " (map frame taken as the ground-truth frame)";
  }
  out << "\n";
  out << "perception    ";
  if (run.perception) {
    out << run.sequence << " (" << run.perception->frames_read << " observed frames, "
        << run.detections << " detections)\n";
  } else {
    out << "none ("
        << (run.sequence.empty() ? "no sequence with perception/"
                                 : "the map's objects list no observations")
        << ")\n";
  }
  out << "\n";
  out << "objects       precision " << Fixed(result.precision, 3)
      << ratio(result.matches.size(), result.estimated_objects) << "  recall "
      << Fixed(result.recall, 3) << ratio(result.matches.size(), result.gt_objects);
  if (result.recall_visible) {
    out << "  visible recall " << Fixed(*result.recall_visible, 3)
        << ratio(*result.matched_visible_gt, *result.visible_gt);
  }
  out << "\n              duplicates " << result.duplicate_estimates.size() << ", false positives "
      << result.false_estimates.size() << ", missed " << result.missed_gt.size() << " (gate "
      << result.options.max_centre_distance_m << " m"
      << (result.options.match_classes ? ", same class" : ", any class") << ")\n";
  if (result.recall_visible) {
    // Objects detected in fewer than this many observed frames are counted
    // apart among the unmapped: too few views for an ellipsoid.
    constexpr size_t kFewFrames = 3;
    size_t unmapped = 0;
    size_t few = 0;
    size_t merged = 0;
    size_t mislabelled = 0;
    std::vector<double> off;
    for (const MissedObject& m : result.missed_visible) {
      switch (m.cause) {
        case MissCause::kUnmapped:
          ++unmapped;
          if (m.frames < kFewFrames) ++few;
          break;
        case MissCause::kMerged:
          ++merged;
          break;
        case MissCause::kMisplaced:
          off.push_back(m.distance_m);
          break;
        case MissCause::kMislabelled:
          ++mislabelled;
          break;
      }
    }
    out << "              missed visible " << result.missed_visible.size() << ": " << unmapped
        << " unmapped";
    if (static_cast<size_t>(result.options.min_visible_frames) < kFewFrames) {
      out << " (" << few << " seen in fewer than " << kFewFrames << " observed frames)";
    }
    out << ", " << merged << " merged into another object's estimate, " << off.size()
        << " misplaced";
    if (!off.empty()) out << " (median " << Fixed(ComputeErrorStats(off).median, 1) << " m off)";
    out << ", " << mislabelled << " mislabelled\n";
    // The false positives by whose detections they hold.
    std::map<FalseCause, size_t> false_causes;
    std::vector<double> piece_off;
    for (const FalseEstimate& f : result.false_positives) {
      ++false_causes[f.cause];
      if (f.cause == FalseCause::kPiece) piece_off.push_back(f.distance_m);
    }
    out << "              false positives " << result.false_positives.size() << ": "
        << false_causes[FalseCause::kPiece] << " pieces of found objects";
    if (!piece_off.empty()) {
      out << " (median " << Fixed(ComputeErrorStats(piece_off).median, 1) << " m off)";
    }
    out << ", " << false_causes[FalseCause::kMisplaced] << " misplaced (missed objects' own), "
        << false_causes[FalseCause::kMislabelled] << " mislabelled, "
        << false_causes[FalseCause::kFalseDetections] << " of false detections only\n";
  }
  if (!result.by_min_frames.empty()) {
    // matched / detected in at least that many observed frames.
    out << "by frames     ";
    for (size_t k = 0; k < result.by_min_frames.size(); ++k) {
      const FramesBin& bin = result.by_min_frames[k];
      out << (k > 0 ? ", " : "") << ">= " << bin.min_frames << " " << bin.matched << "/"
          << bin.gt_objects;
      if (bin.recall) out << " (" << Fixed(*bin.recall, 3) << ")";
    }
    out << " objects matched, by the observed frames detecting them\n";
  }
  if (!result.by_range.empty()) {
    // matched / visible (or / all, without perception) per bin.
    out << "by range      ";
    const auto edge = [](double metres) {
      std::ostringstream text;
      text << metres;  // 10, 2.5, 0.25
      return text.str();
    };
    for (size_t k = 0; k < result.by_range.size(); ++k) {
      const RangeBin& bin = result.by_range[k];
      out << (k > 0 ? ", " : "") << edge(bin.from_m)
          << (bin.to_m ? "-" + edge(*bin.to_m) : std::string("+")) << " m "
          << (bin.visible_gt ? *bin.matched_visible_gt : bin.matched) << "/"
          << (bin.visible_gt ? *bin.visible_gt : bin.gt_objects);
    }
    out << (result.visible_gt ? " visible" : "") << " objects matched, by closest approach\n";
  }
  out << "centre error  median " << Fixed(result.centre_error_m.median, 3) << " m, rmse "
      << Fixed(result.centre_error_m.rmse, 3) << " m, max " << Fixed(result.centre_error_m.max, 3)
      << " m over " << result.centre_error_m.count << " matches\n";
  out << "3-D IoU       median " << Fixed(result.iou.median, 3) << ", mean "
      << Fixed(result.iou.mean, 3) << ", min " << Fixed(result.iou.min, 3) << "\n";
  out << "association   ";
  if (result.association) {
    const AssociationEvaluation& a = *result.association;
    out << "precision " << Fixed(a.precision, 4) << "  recall " << Fixed(a.recall, 4) << "  F1 "
        << Fixed(a.f1, 4) << " over " << a.true_detections << " true detections ("
        << a.assigned_detections << " in objects)";
    if (a.unresolved_observations > 0) {
      out << "; " << a.unresolved_observations << " observations name no detection";
    }
    out << "\n";
  } else {
    out << "n/a\n";
  }
  if (result.uncertainty) {
    const UncertaintyEvaluation& u = *result.uncertainty;
    out << "uncertainty   sigma-error rank correlation "
        << (u.rank_correlation ? Fixed(*u.rank_correlation, 3) : std::string("n/a")) << " over "
        << u.ranked_objects << " objects; normalized error median "
        << Fixed(u.normalized_error_median, 2) << ", " << Fixed(100.0 * u.within_3_sigma, 1)
        << "% within 3 sigma (" << u.matched_objects << " matches)\n";
  }
  if (result.embeddings) {
    const EmbeddingEvaluation& e = *result.embeddings;
    out << "embeddings    cosine to the true embedding median " << Fixed(e.cosine.median, 3)
        << " (min " << Fixed(e.cosine.min, 3) << "); nearest true embedding is its own object's "
        << Fixed(100.0 * e.nearest_is_own, 1) << "%, of its class "
        << Fixed(100.0 * e.nearest_has_class, 1) << "% (" << e.matched_objects << " matches, "
        << e.gt_with_embedding << " candidates)\n";
  }
  out << "\n";
  char line[256];
  std::snprintf(line, sizeof(line), "%-20s %6s %7s %6s %7s %5s %9s %7s %10s %7s\n", "class", "gt",
                "visible", "est", "matched", "dup", "precision", "recall", "centre_med", "iou_med");
  out << line;
  for (const ClassEvaluation& c : result.classes) {
    const std::string visible = c.visible_gt ? std::to_string(*c.visible_gt) : "-";
    std::snprintf(line, sizeof(line), "%-20s %6zu %7s %6zu %7zu %5zu %9.3f %7.3f %10.3f %7.3f\n",
                  c.name.c_str(), c.gt_objects, visible.c_str(), c.estimated_objects, c.matched_gt,
                  c.duplicates, c.precision, c.recall, c.centre_error_m.median, c.iou.median);
    out << line;
  }
}

void RegisterEvalObjectsCommand(CLI::App* eval, CommandContext& context) {
  auto flags = std::make_shared<EvalObjectsFlags>();
  CLI::App* command =
      eval->add_subcommand("objects",
                           "Compare a map's objects with ground-truth objects (precision, recall, "
                           "centre error, 3-D IoU, association)");
  AddCommonFlags(command, &context);
  command->add_option("--map", flags->map, "Map directory")->required();
  command->add_option("--gt", flags->gt_path, "Ground-truth objects (objects_gt.json)")->required();
  command->add_option("--sequence", flags->sequence,
                      "Sequence whose perception/ gives the association metrics (default: the "
                      "folder of --gt when it has perception/)");
  command->add_option("--version", flags->version, "Map version (default: the latest)");
  command->add_option("--session", flags->session,
                      "Evaluate the objects (and keyframes) of this session (name or id)");
  command
      ->add_option("--max-distance", flags->max_distance,
                   "Largest centre distance (m) for a match and for duplicates")
      ->capture_default_str();
  command->add_flag("--any-class", flags->any_class,
                    "Match regardless of class (default: label must equal the class)");
  command->add_option("--iou-samples", flags->iou_samples, "Chords per ellipsoid for the 3-D IoU")
      ->capture_default_str();
  command
      ->add_option("--min-visible-frames", flags->min_visible_frames,
                   "A ground-truth object is visible when detected in this many observed frames")
      ->capture_default_str();
  command
      ->add_option("--range-bins", flags->range_bins,
                   "Upper edges (m) of the recall-by-range bins over the objects' closest "
                   "approach to the keyframes, comma-separated, increasing ('' = one bin)")
      ->capture_default_str();
  command
      ->add_option("--align", flags->align,
                   "Map to ground-truth frame: auto (se3 when a ground-truth trajectory is "
                   "found), none, se3 or sim3")
      ->capture_default_str();
  command->add_option("--gt-trajectory", flags->gt_trajectory,
                      "Ground-truth trajectory for --align (default: groundtruth.tum of the "
                      "sequence or beside --gt)");

  command->callback([flags, &context]() {
    ObjectEvalOptions options;
    options.max_centre_distance_m =
        ParsePositiveDouble(flags->max_distance, "--max-distance", false, "metres");
    options.iou_samples =
        ParseCount(flags->iou_samples, "--iou-samples", 16, "an integer in [16, 10000000]");
    options.match_classes = !flags->any_class;
    options.min_visible_frames =
        ParseCount(flags->min_visible_frames, "--min-visible-frames", 1, "an integer >= 1");
    options.range_bins_m.clear();
    if (!Trim(flags->range_bins).empty()) {
      for (const std::string& field : Split(flags->range_bins, ',')) {
        options.range_bins_m.push_back(
            ParsePositiveDouble(Trim(field), "--range-bins", false, "metres"));
      }
    }
    const std::string bins = RangeBinsProblem(options.range_bins_m);
    if (!bins.empty()) ThrowInputError("--range-bins", bins);
    options.Check();
    const std::string align = ToLower(flags->align);
    const bool auto_align = align == "auto";
    const AlignmentMode mode =
        auto_align ? AlignmentMode::kSe3 : ParseAlignmentMode(flags->align, "--align");

    EvalObjectsContext run;
    const std::unique_ptr<MapStore> store = MapStore::Open(flags->map);
    const MapVersion latest = store->latest_version();
    if (latest == 0) ThrowInputError(flags->map, "the map is empty (nothing committed yet)");
    run.version =
        flags->version.empty() ? latest : ParseMapVersion(flags->version, latest, "--version");
    const SceneGraph graph = store->Load(run.version);
    const std::optional<NodeId> session = FindSession(graph, flags->session, "--session");
    if (session) run.session_name = graph.GetNode(*session).As<SessionAttributes>().name;
    run.estimates = EstimatedObjectsFromGraph(graph, session, flags->map);
    if (run.estimates.empty()) {
      ThrowInputError(flags->map, "version " + std::to_string(run.version) + " has no objects" +
                                      (session ? " of session " + flags->session : "") +
                                      " (object layer empty): nothing to evaluate");
    }
    run.gt = ReadObjectsGroundTruth(flags->gt_path);

    // Into the ground-truth frame.
    run.sequence = FindObjectsSequence(*flags);
    const Trajectory keyframes = KeyframeTrajectoryOf(graph, session);
    const std::string trajectory_path = FindGroundTruthTrajectory(*flags, run.sequence);
    if (mode != AlignmentMode::kNone &&
        !(auto_align && (trajectory_path.empty() || keyframes.empty()))) {
      if (trajectory_path.empty()) {
        ThrowInputError("--align", "needs a ground-truth trajectory (--gt-trajectory)");
      }
      // Keyframes of several sessions (a merged map) may share timestamps
      // while only one session drove the ground-truth trajectory.
      if (!session) {
        std::set<NodeId> keyframe_sessions;
        for (const NodeId id : graph.NodesOfType(NodeType::kKeyframe)) {
          keyframe_sessions.insert(graph.GetNode(id).As<KeyframeAttributes>().session);
        }
        if (keyframe_sessions.size() > 1) {
          ThrowInputError("--session", "the map's keyframes belong to " +
                                           std::to_string(keyframe_sessions.size()) +
                                           " sessions; choose the one that drove the ground "
                                           "truth with --session (or --align none)");
        }
      }
      run.gt_trajectory = trajectory_path;
      run.alignment = AlignMapToGroundTruth(keyframes, ReadTrajectory(trajectory_path), mode);
      TransformEstimates(run.alignment.gt_from_map, &run.estimates);
    }

    // Perception of the observed frames.
    std::vector<DetectionTruth> detections;
    const std::set<int64_t> observed = ObservedTimestamps(run.estimates);
    if (!run.sequence.empty() && !observed.empty()) {
      DetectionTruthSummary summary;
      detections = ReadDetectionTruth(run.sequence, observed, &summary);
      if (summary.frames_read == 0) {
        ThrowInputError(run.sequence, "none of the " + std::to_string(observed.size()) +
                                          " frames the map's objects observed has a perception "
                                          "file here (a different sequence?)");
      }
      run.perception = summary;
      run.detections = detections.size();
    }
    // The drive, for the recall by range: the keyframes in the ground-truth frame.
    std::vector<Eigen::Vector3d> drive;
    drive.reserve(keyframes.size());
    for (const StampedPose& pose : keyframes.poses) {
      drive.push_back(run.alignment.gt_from_map * pose.world_from_body.translation);
    }
    const ObjectEvaluation result =
        EvaluateObjects(run.gt, run.estimates, options, run.perception ? &detections : nullptr,
                        drive.empty() ? nullptr : &drive);

    if (context.json) {
      nlohmann::json json = result.ToJson(run.gt, run.estimates);
      json["map"] = flags->map;
      json["version"] = run.version;
      json["session"] =
          run.session_name.empty() ? nlohmann::json(nullptr) : nlohmann::json(run.session_name);
      json["gt"] = flags->gt_path;
      json["sequence"] =
          run.sequence.empty() ? nlohmann::json(nullptr) : nlohmann::json(run.sequence);
      Eigen::Quaterniond q = run.alignment.gt_from_map.rotation.normalized();
      if (q.w() < 0.0) q.coeffs() = -q.coeffs();
      const Eigen::Vector3d& t = run.alignment.gt_from_map.translation;
      json["alignment"] = {
          {"mode", AlignmentModeName(run.alignment.mode)},
          {"gt_trajectory",
           run.gt_trajectory.empty() ? nlohmann::json(nullptr) : nlohmann::json(run.gt_trajectory)},
          {"pairs", run.alignment.pairs},
          {"rotation", {q.x(), q.y(), q.z(), q.w()}},
          {"translation", {t.x(), t.y(), t.z()}},
          {"scale", run.alignment.gt_from_map.scale},
          {"position_rmse_m", run.alignment.position_rmse_m}};
      if (run.perception) {
        json["perception"] = {{"frames_observed", run.perception->frames_requested},
                              {"frames_read", run.perception->frames_read},
                              {"frames_not_listed", run.perception->frames_not_listed},
                              {"frames_without_file", run.perception->frames_without_file},
                              {"detections", run.detections}};
      } else {
        json["perception"] = nullptr;
      }
      context.PrintJson(json);
    } else {
      PrintObjectsHuman(context.Out(), *flags, run, result);
    }
  });
}

}  // namespace

void RegisterEvalCommand(CLI::App& app, CommandContext& context) {
  CLI::App* eval = app.add_subcommand("eval", "Evaluate results against ground truth");
  AddCommonFlags(eval, &context);
  eval->require_subcommand(1);
  RegisterEvalTrajCommand(eval, context);
  RegisterEvalObjectsCommand(eval, context);
}

}  // namespace mcoo::cli
