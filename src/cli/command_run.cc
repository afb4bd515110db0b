// mcoo run: SLAM over a sequence (native, EuRoC or KITTI): trajectory,
// keyframes, map points, written to the map store as one new version.
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <future>
#include <memory>
#include <algorithm>
#include <optional>
#include <thread>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>

#include "cli/app.h"
#include "cli/progress.h"
#include "graph/util/error.h"
#include "slam/pipeline/map_writer.h"
#include "slam/pipeline/run_evaluation.h"
#include "slam/pipeline/slam_system.h"

namespace mcoo::cli {
namespace {

using nlohmann::json;

struct RunFlags {
  std::string sequence;
  std::string format;
  std::string map;
  std::string config;
  std::string session;
  std::string trajectory;
  std::string keyframes;
  std::string config_out;
  std::string missing_image = "skip_frame";
  size_t max_frames = 0;
  size_t start_frame = 0;
  bool sync = false;
  bool live = false;
  bool profile = false;
  bool no_eval = false;
  bool no_objects = false;
};

void WriteTextFile(const std::string& path, const std::string& content, const char* what) {
  const std::filesystem::path target(path);
  if (target.has_parent_path()) {
    std::error_code error;
    std::filesystem::create_directories(target.parent_path(), error);
  }
  std::ofstream out(path);
  out << content;
  out.close();
  if (!out) ThrowInputError(path, std::string("cannot write the ") + what);
}

void WriteTrajectoryFile(const std::string& path, const Trajectory& trajectory,
                         const char* what) {
  std::ostringstream text;
  WriteTum(text, trajectory);
  WriteTextFile(path, text.str(), what);
}

// Where the effective configuration goes: --config-out, else next to the
// trajectory or keyframes output.
std::string ConfigOutPath(const RunFlags& flags) {
  if (!flags.config_out.empty()) return flags.config_out;
  const std::string& anchor = !flags.trajectory.empty() ? flags.trajectory : flags.keyframes;
  if (anchor.empty()) return "";
  std::filesystem::path path(anchor);
  path.replace_extension(".config.yaml");
  return path.string();
}

json StagesJson(const std::vector<StageStats>& stages) {
  json document = json::object();
  for (const StageStats& stage : stages) {
    document[stage.name] = {{"count", stage.count},
                            {"median_ms", stage.median_ms},
                            {"p95_ms", stage.p95_ms},
                            {"max_ms", stage.max_ms},
                            {"total_ms", stage.total_ms}};
  }
  return document;
}

void RunSlam(CommandContext& context, const RunFlags& flags) {
  SlamOptions options;
  if (!flags.config.empty()) ReadSlamConfig(flags.config, &options);
  if (flags.sync) options.mapping.async = false;
  options.Check();

  SequenceOptions sequence_options;
  sequence_options.max_frames = flags.max_frames;
  sequence_options.start_frame = flags.start_frame;
  // Detections are read after tracking, for the keyframes only.
  sequence_options.read_perception = false;
  const auto policy = ParseMissingImagePolicy(flags.missing_image);
  if (!policy) {
    ThrowInputError("--missing-image", "must be skip_frame, allow_partial or fail, got '" +
                                           flags.missing_image + "'");
  }
  sequence_options.missing_image = *policy;
  std::unique_ptr<SequenceReader> reader;
  if (flags.format.empty() || flags.format == "auto") {
    reader = OpenSequence(flags.sequence, sequence_options);
  } else {
    const auto format = ParseSequenceFormat(flags.format);
    if (!format) ThrowInputError("--format", "must be auto, native, euroc or kitti");
    reader = OpenSequence(flags.sequence, *format, sequence_options);
  }
  if (reader->size() == 0) ThrowInputError(flags.sequence, "the sequence has no frames");

  const std::string config_yaml = SlamConfigToYaml(options);
  const std::string config_path = ConfigOutPath(flags);
  if (!config_path.empty()) WriteTextFile(config_path, config_yaml, "effective configuration");

  const auto start = std::chrono::steady_clock::now();
  SlamSystem slam(reader->rig(), options);
  if (options.mapping.object_aided_matching && !reader->perception_dir().empty()) {
    // The mapping thread reads each new keyframe's detections itself.
    SequenceReader* source = reader.get();
    slam.SetPerceptionSource([source](size_t index) { return source->ReadPerceptionOf(index); });
  }
  ProgressBar bar("run", reader->size(), context.Err(), context.stderr_is_terminal);
  size_t processed = 0;
  // Decoding the next multi-frame's images overlaps tracking the current one
  // (the reader is used by one thread at a time: each read starts after the
  // previous one was collected).
  // --live: the latency from each multi-frame's release to its pose.
  StageTimer live_timer;
  double decode_seconds = 0.0;  // --live: decoding every image before the replay
  if (flags.live) {
    // As a camera driver delivers them: decoded beforehand, each released
    // at its timestamp (relative to the first), tracked as soon as the
    // previous one is done. A frame released while the tracker is still
    // busy waits, and that wait counts in its latency.
    std::vector<MultiFrame> frames;
    while (std::optional<MultiFrame> frame = reader->Next()) frames.push_back(std::move(*frame));
    const auto zero = std::chrono::steady_clock::now();
    decode_seconds = std::chrono::duration<double>(zero - start).count();
    const int64_t first_ns = frames.empty() ? 0 : frames.front().timestamp_ns;
    for (const MultiFrame& frame : frames) {
      const auto release = zero + std::chrono::nanoseconds(frame.timestamp_ns - first_ns);
      std::this_thread::sleep_until(release);
      const auto begin = std::chrono::steady_clock::now();
      const FrameResult result = slam.Track(frame);
      const auto end = std::chrono::steady_clock::now();
      const double queued_ms =
          std::max(0.0, std::chrono::duration<double, std::milli>(begin - release).count());
      const double pose_ms = result.pose_ms > 0.0
                                 ? result.pose_ms
                                 : std::chrono::duration<double, std::milli>(end - begin).count();
      live_timer.Record("live_latency", queued_ms + pose_ms);
      live_timer.Record("live_queued", queued_ms);
      bar.Update(++processed);
    }
  } else {
    const auto read_next = [&reader] { return reader->Next(); };
    std::future<std::optional<MultiFrame>> next = std::async(std::launch::async, read_next);
    while (std::optional<MultiFrame> frame = next.get()) {
      next = std::async(std::launch::async, read_next);
      slam.Track(*frame);
      bar.Update(++processed);
    }
  }
  slam.Finish();
  bar.Finish();
  // Tracking and mapping time (with --live, the replay after decoding).
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count() -
      decode_seconds;

  // Object landmarks from the keyframes' detections (perception/<frame>.json,
  // parsed here for the keyframes only: tracking never waits for JSON).
  std::optional<objects::ObjectMapper> object_map;
  double object_seconds = 0.0;
  if (!flags.no_objects && !reader->perception_dir().empty()) {
    const auto object_start = std::chrono::steady_clock::now();
    for (const auto& [keyframe, index] : slam.keyframe_indices()) {
      if (slam.HasKeyframePerception(keyframe)) continue;  // read by object-aided mapping
      if (std::optional<FramePerception> perception = reader->ReadPerceptionOf(index)) {
        slam.SetKeyframePerception(keyframe, std::move(*perception));
      }
    }
    const auto seconds_since_start = [&] {
      return std::chrono::duration<double>(std::chrono::steady_clock::now() - object_start).count();
    };
    live_timer.Record("objects_read", 1e3 * seconds_since_start());
    if (slam.keyframes_with_perception() > 0) {
      object_map = slam.MapObjects(options.objects, &live_timer);
    }
    object_seconds = seconds_since_start();
  }
  for (const SequenceIssue& issue : reader->issues()) {
    spdlog::warn("{}", issue.ToString());
  }

  const Trajectory trajectory = slam.FrameTrajectory();
  const Trajectory keyframes = slam.KeyframeTrajectory();
  if (!flags.trajectory.empty()) WriteTrajectoryFile(flags.trajectory, trajectory, "trajectory");
  if (!flags.keyframes.empty()) {
    WriteTrajectoryFile(flags.keyframes, keyframes, "keyframe trajectory");
  }

  size_t tracked = 0;
  for (const FrameResult& result : slam.results()) {
    tracked += result.state == TrackingState::kTracking ? 1 : 0;
  }
  const std::vector<LostInterval> lost = slam.LostIntervals();
  json lost_json = json::array();
  for (const LostInterval& interval : lost) {
    lost_json.push_back({{"first_frame", interval.first_frame},
                         {"last_frame", interval.last_frame},
                         {"frames", interval.frames},
                         {"recovered", interval.recovered}});
  }
  std::vector<StageStats> stages = slam.timer().Stats();
  for (StageStats& stage : live_timer.Stats()) stages.push_back(std::move(stage));
  json summary = {{"sequence", flags.sequence},
                  {"format", std::string(SequenceFormatName(reader->format()))},
                  {"cameras", reader->rig().size()},
                  {"frames", processed},
                  {"tracked_frames", tracked},
                  {"keyframes", slam.map().keyframes().size()},
                  {"map_points", slam.map().points().size()},
                  {"lost_intervals", lost_json},
                  {"stages", StagesJson(stages)},
                  {"seconds", seconds},
                  {"frames_per_second", seconds > 0.0 ? processed / seconds : 0.0},
                  {"mapping", options.mapping.async ? "async" : "sync"},
                  {"live", flags.live}};
  if (flags.live) summary["decode_seconds"] = decode_seconds;
  if (!config_path.empty()) summary["config"] = config_path;
  if (options.mapping.object_aided_matching) {
    summary["object_aided_matching"] = {{"keyframes_tagged", slam.object_tagged_keyframes()}};
  }
  if (object_map) {
    summary["objects"] = {{"landmarks", object_map->objects().size()},
                          {"keyframes_with_detections", slam.keyframes_with_perception()},
                          {"seconds", object_seconds},
                          {"embedding_dimension", object_map->embedding_dimension()},
                          {"embedding_mismatches", object_map->embedding_mismatches()}};
  }

  // Accuracy against the sequence's ground truth, when it has one.
  std::optional<RunAccuracy> accuracy;
  if (!flags.no_eval && trajectory.size() >= 3) {
    try {
      if (const std::optional<Trajectory> ground_truth = ReadSequenceGroundTruth(*reader)) {
        const bool metric = reader->rig().size() > 1;
        accuracy = EvaluateRun(*ground_truth, trajectory, metric);
        summary["accuracy"] = accuracy->ToJson();
      }
    } catch (const InputError& error) {
      spdlog::warn("ground truth not evaluated: {}", error.what());
    }
  }

  if (!flags.map.empty()) {
    SessionWriteOptions write;
    write.session_name = flags.session;
    write.sequence = std::filesystem::absolute(flags.sequence).lexically_normal().string();
    write.rig = std::to_string(reader->rig().size()) + " cameras";
    write.metadata = {{"config_yaml", config_yaml},
                      {"frames", processed},
                      {"tracked_frames", tracked},
                      {"lost_intervals", lost_json}};
    if (accuracy) write.metadata["accuracy"] = accuracy->ToJson();
    if (object_map) {
      // The body's up the objects used (the config's, else the rig's, else
      // +z): the effective config leaves an unset one out.
      const Eigen::Vector3d up = object_map->options().BodyUp();
      write.metadata["body_up"] = {up.x(), up.y(), up.z()};
      if (object_map->embedding_dimension() > 0) {
        write.embedding_model = slam.PerceptionEmbeddingModel();
        if (write.embedding_model.empty()) write.embedding_model = "unspecified";
      }
    }
    const SessionWriteResult written =
        WriteSlamSession(flags.map, slam.map(), slam.keyframe_frames(), write,
                         object_map ? &*object_map : nullptr);
    if (!written.embedding_problem.empty()) {
      spdlog::warn("objects written without embeddings: {}", written.embedding_problem);
    }
    summary["map"] = {{"path", flags.map},
                      {"version", written.version},
                      {"session", written.session_name},
                      {"objects", written.objects},
                      {"object_embeddings", written.object_embeddings},
                      {"nodes", written.nodes},
                      {"edges", written.edges}};
  }

  if (context.json) {
    context.PrintJson(summary);
    return;
  }
  std::ostream& out = context.Out();
  out << "run " << flags.sequence << " (" << SequenceFormatName(reader->format()) << ", "
      << reader->rig().size() << " cameras): " << processed << " frames, " << tracked
      << " tracked, " << slam.map().keyframes().size() << " keyframes, "
      << slam.map().points().size() << " map points\n";
  out << "  time: " << Fixed(seconds, 1) << " s (" << Fixed(seconds > 0 ? processed / seconds : 0, 1)
      << " frames/s, mapping " << (options.mapping.async ? "async" : "sync") << ")\n";
  if (object_map) {
    out << "  objects: " << object_map->objects().size() << " landmarks from the detections of "
        << slam.keyframes_with_perception() << " keyframes (" << Fixed(object_seconds, 1)
        << " s)\n";
  }
  if (lost.empty()) {
    out << "  tracking: never lost\n";
  } else {
    for (const LostInterval& interval : lost) {
      out << "  lost: frames " << interval.first_frame << "-" << interval.last_frame << " ("
          << interval.frames << " frames, " << (interval.recovered ? "relocalized" : "not recovered")
          << ")\n";
    }
  }
  if (accuracy) {
    out << "  accuracy (" << AlignmentModeName(accuracy->alignment)
        << " alignment): ATE RMSE " << Fixed(accuracy->ate_rmse_m, 3) << " m = "
        << Fixed(accuracy->ate_percent_of_path, 2) << "% of " << Fixed(accuracy->path_length_m, 1)
        << " m, scale error " << Fixed(100.0 * accuracy->scale_error, 2) << "%\n";
  }
  if (!flags.trajectory.empty()) out << "  trajectory: " << flags.trajectory << "\n";
  if (!flags.keyframes.empty()) out << "  keyframes: " << flags.keyframes << "\n";
  if (!config_path.empty()) out << "  config: " << config_path << "\n";
  if (summary.contains("map")) {
    out << "  map: " << flags.map << " version " << summary["map"]["version"].get<uint64_t>()
        << " (session " << summary["map"]["session"].get<std::string>();
    if (const size_t embedded = summary["map"]["object_embeddings"].get<size_t>(); embedded > 0) {
      out << "; " << embedded << " of " << summary["map"]["objects"].get<size_t>()
          << " objects with fused embeddings";
    }
    out << ")\n";
  }
  if (flags.profile) {
    out << "  profile (ms):      count   median      p95      max      total\n";
    for (const StageStats& stage : stages) {
      char line[160];
      std::snprintf(line, sizeof(line), "    %-16s %7zu %8.2f %8.2f %8.2f %10.0f\n",
                    stage.name.c_str(), stage.count, stage.median_ms, stage.p95_ms, stage.max_ms,
                    stage.total_ms);
      out << line;
    }
  }
}

}  // namespace

void RegisterRunCommand(CLI::App& app, CommandContext& context) {
  CLI::App* command = app.add_subcommand(
      "run", "Run SLAM over a sequence: trajectory, keyframes and map points, written to a map");
  AddCommonFlags(command, &context);
  auto flags = std::make_shared<RunFlags>();
  command->add_option("--sequence", flags->sequence, "Sequence folder (native, EuRoC or KITTI)")
      ->required();
  command->add_option("--format", flags->format, "Sequence format: auto, native, euroc, kitti")
      ->capture_default_str();
  command->add_option("--map", flags->map,
                      "Map folder to commit the session to (created if absent)");
  command->add_option("--config", flags->config, "YAML file overriding SLAM options")
      ->check(CLI::ExistingFile);
  command->add_option("--session", flags->session, "Session name (default session-<N>)");
  command->add_option("--max-frames", flags->max_frames, "Process at most N frames (0 = all)");
  command->add_option("--start-frame", flags->start_frame, "Skip the first N listed frames");
  command->add_option("--trajectory", flags->trajectory,
                      "Write every tracked frame's world_from_body (TUM)");
  command->add_option("--keyframes", flags->keyframes, "Write the keyframe poses (TUM)");
  command->add_option("--config-out", flags->config_out,
                      "Write the effective configuration here (default: next to --trajectory)");
  command->add_option("--missing-image", flags->missing_image,
                      "Frames with missing images: skip_frame, allow_partial (track with the "
                      "other cameras) or fail")
      ->capture_default_str();
  command->add_flag("--sync", flags->sync,
                    "Map in the tracking thread (deterministic; slower than real time)");
  command->add_flag("--live", flags->live,
                    "Replay as a live rig: decode every image first, release each multi-frame "
                    "at its timestamp, report the latency from release to pose (stage "
                    "live_latency)");
  command->add_flag("--profile", flags->profile, "Print per-stage timings");
  command->add_flag("--no-objects", flags->no_objects,
                    "Ignore perception/: no object landmarks");
  command->add_flag("--no-eval", flags->no_eval,
                    "Do not compare with the sequence's ground truth");
  command->callback([&context, flags]() { RunSlam(context, *flags); });
}

}  // namespace mcoo::cli
