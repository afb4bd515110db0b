// mcoo synth: render the synthetic surround-view town to a native sequence folder,
// and optionally write its ground-truth scene graph to a map (--gt-map).
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <memory>
#include <optional>
#include <sstream>
#include <system_error>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "cli/app.h"
#include "cli/progress.h"
#include "graph/store/map_store.h"
#include "graph/util/error.h"
#include "slam/rig/rig_presets.h"
#include "slam/synthetic/drive.h"
#include "slam/synthetic/gt_scene_graph.h"
#include "slam/synthetic/object_catalog.h"
#include "slam/synthetic/synthetic_sequence.h"
#include "slam/synthetic/world.h"

namespace mcoo::cli {
namespace {

using nlohmann::json;

std::string Percent(int64_t count, int64_t total) {
  return total > 0 ? Fixed(100.0 * static_cast<double>(count) / static_cast<double>(total), 1) + "%"
                   : "n/a";
}

std::string Plural(int64_t count, const std::string& word) {
  return std::to_string(count) + " " + word + (count == 1 ? "" : "s");
}

// What --gt-map wrote.
struct GtMapReport {
  synthetic::GtMapSummary map;
  synthetic::GtSceneGraphStats stats;
  double seconds = 0.0;
};

// Builds the ground-truth graph of the drive `options` describe (the same
// world, drive and rig as the sequence) and commits it to `map_dir`.
GtMapReport WriteGtMap(const synthetic::SynthOptions& requested,
                       const synthetic::GtSceneGraphOptions& graph_options,
                       const std::string& map_dir) {
  const auto start = std::chrono::steady_clock::now();
  const synthetic::SynthOptions options = synthetic::ResolveSynthSeeds(requested);
  const Rig rig = MakeRigPreset(options.rig);
  const synthetic::SyntheticWorld world(options.world);
  const synthetic::Drive drive(world.roads(), options.drive);
  synthetic::GtSceneGraphOptions graph_run = graph_options;
  graph_run.seed = options.seed;
  graph_run.sequence = options.out_dir.string();
  graph_run.rig_name = options.rig.preset;
  graph_run.threads = options.render.threads;
  GtMapReport report;
  const SceneGraph graph =
      synthetic::BuildGroundTruthSceneGraph(world, drive, rig, graph_run, &report.stats);
  const std::string session =
      graph.GetNode(graph.NodesOfType(NodeType::kSession).front()).As<SessionAttributes>().name;
  report.map = synthetic::WriteGroundTruthMap(graph, map_dir, session);
  report.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return report;
}

// --class-embedding: the class prototype as a JSON array, a file that
// `mcoo query --embedding` reads.
void WriteClassEmbedding(const CommandContext& context, const std::string& class_name,
                         int dimension, const std::string& path) {
  std::error_code error;
  if (std::filesystem::is_directory(path, error)) {
    ThrowInputError(path, "is a folder; --class-embedding writes --out as a file");
  }
  const std::vector<float> prototype = synthetic::SyntheticClassEmbedding(class_name, dimension);
  std::ofstream file(path, std::ios::binary | std::ios::trunc);
  if (!file) ThrowInputError(path, "cannot open for writing");
  file << json(prototype).dump() << "\n";
  if (!file.flush()) ThrowInputError(path, "write failed");
  const bool known = synthetic::FindObjectClass(class_name) != nullptr;
  const EmbeddingModel model = synthetic::SyntheticEmbeddingModel(dimension);
  if (context.json) {
    context.PrintJson({{"out", path},
                       {"class", class_name},
                       {"model", model.name},
                       {"dimension", model.dimension},
                       {"known_class", known}});
    return;
  }
  context.Out() << "wrote " << path << ": prototype of '" << class_name << "' in "
                << model.ToString()
                << (known ? "" : " (not a class of the synthetic world: its own direction)")
                << "\n";
}

void PrintSummary(const CommandContext& context, const synthetic::SynthOptions& options,
                  const synthetic::SynthSummary& summary, const std::optional<GtMapReport>& gt) {
  const synthetic::PerceptionStats& p = summary.perception;
  const synthetic::TrajectoryStats& t = summary.trajectory;
  if (context.json) {
    json gt_json = nullptr;
    if (gt) {
      gt_json = {{"map", gt->map.map_dir.string()},
                 {"version", gt->map.version},
                 {"nodes", gt->map.nodes},
                 {"edges", gt->map.edges},
                 {"keyframes", gt->stats.keyframes},
                 {"objects", gt->stats.objects},
                 {"objects_seen", gt->stats.objects_seen},
                 {"observations", gt->stats.observations},
                 {"loops", gt->stats.loops},
                 {"points", gt->stats.points},
                 {"bytes_on_disk", gt->map.bytes_on_disk},
                 {"seconds", gt->seconds}};
    }
    context.PrintJson({{"out", summary.out_dir.string()},
                       {"frames", summary.frames},
                       {"cameras", summary.cameras},
                       {"rig", options.rig.preset},
                       {"width", summary.width},
                       {"height", summary.height},
                       {"seed", options.seed},
                       {"objects", summary.objects},
                       {"object_classes", summary.object_classes},
                       {"path_length_m", t.path_length_m},
                       {"loop_count", t.loop_count},
                       {"same_direction_revisits", t.same_direction_revisits},
                       {"opposite_direction_revisits", t.opposite_direction_revisits},
                       {"perception",
                        {{"written", options.write_perception},
                         {"detections", p.detections},
                         {"detectable", p.detectable},
                         {"missed", p.missed},
                         {"false_positives", p.false_positives},
                         {"label_confusions", p.label_confusions},
                         {"track_switches", p.track_switches},
                         {"track_swaps", p.track_swaps},
                         {"truncated", p.truncated}}},
                       {"images", options.write_images},
                       {"gt_map", gt_json},
                       {"seconds", summary.seconds}});
    return;
  }
  std::ostream& out = context.Out();
  out << "wrote " << summary.out_dir.string() << ": " << Plural(summary.frames, "frame") << " x "
      << Plural(summary.cameras, "camera") << " (" << options.rig.preset << ", " << summary.width
      << "x" << summary.height << (options.write_images ? "" : ", ground truth only, no images")
      << ")\n";
  out << "  world: " << summary.objects << " objects of " << summary.object_classes
      << " classes along the streets\n";
  out << "  drive: " << Fixed(t.path_length_m, 1) << " m, " << Plural(t.loop_count, "loop") << " ("
      << t.same_direction_revisits << " same-direction, " << t.opposite_direction_revisits
      << " opposite-direction revisits)\n";
  if (options.write_perception) {
    out << "  perception: " << Plural(p.detections, "detection") << "; missed "
        << Percent(p.missed, p.detectable) << ", "
        << Fixed(p.images > 0 ? static_cast<double>(p.false_positives) / p.images : 0.0, 2)
        << " false positives per image, labels confused "
        << Percent(p.label_confusions, p.detectable - p.missed) << ", track switches "
        << Percent(p.track_switches, p.track_continuations) << ", identity swaps " << p.track_swaps
        << " (" << Percent(p.track_swaps, p.track_continuations) << "), truncated "
        << Percent(p.truncated, p.border_touching) << " of border objects";
    if (p.embeddings > 0) {
      out << "; " << Plural(p.embeddings, "embedding") << " ("
          << options.perception.embeddings.dimension << "-d)";
    }
    out << "\n";
  }
  if (gt) {
    out << "  gt-map: " << gt->map.map_dir.string() << " version " << gt->map.version << ": "
        << Plural(static_cast<int64_t>(gt->map.nodes), "node") << ", "
        << Plural(static_cast<int64_t>(gt->map.edges), "edge") << " ("
        << Plural(static_cast<int64_t>(gt->stats.keyframes), "keyframe") << ", "
        << gt->stats.objects << " objects of which " << gt->stats.objects_seen << " seen, "
        << Plural(static_cast<int64_t>(gt->stats.observations), "observation") << ", "
        << Plural(static_cast<int64_t>(gt->stats.loops), "loop edge") << ", "
        << Plural(static_cast<int64_t>(gt->stats.points), "point") << "), "
        << Fixed(static_cast<double>(gt->map.bytes_on_disk) / (1 << 20), 1) << " MiB, "
        << Fixed(gt->seconds, 1) << " s\n";
  }
  if (options.write_images) {
    out << "  time: " << Fixed(summary.seconds, 1) << " s ("
        << Fixed(summary.seconds > 0 ? summary.frames / summary.seconds : 0.0, 1) << " frames/s)\n";
  } else {
    out << "  time: " << Fixed(summary.seconds + (gt ? gt->seconds : 0.0), 1) << " s\n";
  }
}

}  // namespace

void RegisterSynthCommand(CLI::App& app, CommandContext& context) {
  CLI::App* command = app.add_subcommand(
      "synth",
      "Render the synthetic surround-view town to a sequence folder: images, perception, ground "
      "truth");
  AddCommonFlags(command, &context);

  struct Flags {
    std::string out;
    std::string errors_path;
    std::string gt_map;
    std::string class_embedding;
    bool perfect = false;
    bool no_perception = false;
    bool no_images = false;
    bool detection_embeddings = false;
  };
  auto flags = std::make_shared<Flags>();
  auto options = std::make_shared<synthetic::SynthOptions>();
  auto gt_options = std::make_shared<synthetic::GtSceneGraphOptions>();

  command
      ->add_option("--out", flags->out,
                   "Output sequence folder (absent, empty or an earlier sequence)")
      ->required();
  command->add_option("--rig", options->rig.preset, "Rig preset")
      ->check(CLI::IsMember(RigPresetNames()))
      ->capture_default_str();
  command
      ->add_option("--model", options->rig.model,
                   "Lens model (default: mei for surround rigs, pinhole otherwise)")
      ->check(CLI::IsMember({"mei", "kb", "ds", "eucm", "pinhole"}));
  command->add_option("--width", options->rig.width, "Image width in pixels")
      ->check(CLI::Range(16, 8192))
      ->capture_default_str();
  command->add_option("--height", options->rig.height, "Image height in pixels")
      ->check(CLI::Range(16, 8192))
      ->capture_default_str();
  command->add_option("--frames", options->drive.frames, "Number of frames (at --rate)")
      ->check(CLI::Range(1, 1000000))
      ->capture_default_str();
  command
      ->add_option("--rate", options->drive.rate_hz,
                   "Frame rate in Hz (lower: more motion and rotation between frames)")
      ->check(CLI::Range(0.5, 200.0))
      ->capture_default_str();
  command->add_option("--speed", options->drive.speed_mps, "Cruise speed in m/s")
      ->check(CLI::Range(0.5, 30.0))
      ->capture_default_str();
  command
      ->add_option("--seed", options->seed, "Seed of the town, the drive, the noise and the errors")
      ->capture_default_str();
  CLI::Option* perfect =
      command->add_flag("--perfect", flags->perfect, "Perfect perception: no detection errors");
  command
      ->add_option("--errors", flags->errors_path,
                   "YAML or JSON file with perception error rates (miss_rate, "
                   "false_positive_rate, label_confusion_rate, track_switch_rate, track_swap_rate, "
                   "contour_noise_px, bbox_noise_px, truncation_rate); unlisted rates are 0")
      ->check(CLI::ExistingFile)
      ->excludes(perfect);
  command->add_flag("--motion-blur", options->render.motion_blur,
                    "Integrate each pixel over the exposure (slower)");
  command->add_option("--format", options->image_format, "Image format")
      ->check(CLI::IsMember({"png", "jpg"}))
      ->capture_default_str();
  command->add_option("--threads", options->render.threads, "Worker threads (0 = all cores)")
      ->check(CLI::Range(0, 256));
  command->add_flag("--instance-ids", options->write_instance_ids,
                    "Also write 16-bit instance-id images (instances/<camera>/<frame>.png)");
  command->add_flag("--masks", options->perception.write_masks,
                    "Attach an RLE mask to every detection");
  command->add_flag("--no-perception", flags->no_perception, "Do not write perception/");
  command
      ->add_flag("--detection-embeddings", flags->detection_embeddings,
                 "Give every detection an embedding in the synthetic model "
                 "(mcoo-synthetic-class-v1, --embedding-dim; its object's ground-truth "
                 "embedding plus view noise), which `mcoo run` fuses into object embeddings")
      ->excludes("--no-perception");
  command
      ->add_flag("--no-images", flags->no_images,
                 "Render nothing: write only synth.json, rig.yaml and the ground truth (and the "
                 "--gt-map); no images, frames.csv or perception")
      ->excludes("--instance-ids")
      ->excludes("--masks")
      ->excludes("--motion-blur")
      ->excludes("--detection-embeddings");
  CLI::Option* gt_map =
      command
          ->add_option("--gt-map", flags->gt_map,
                       "Also write the ground-truth scene graph to this map folder as one new "
                       "version (the map is created when absent)")
          ->type_name("MAPDIR");
  command
      ->add_option("--keyframe-every", gt_options->keyframe_every,
                   "Ground-truth map: every N-th frame is a keyframe")
      ->check(CLI::Range(1, 100000))
      ->needs(gt_map)
      ->capture_default_str();
  command
      ->add_option("--gt-points-per-keyframe", gt_options->points_per_keyframe,
                   "Ground-truth map: surface points ray cast per keyframe (0 = none)")
      ->check(CLI::Range(0, 100000))
      ->needs(gt_map)
      ->capture_default_str();
  CLI::Option* embedding_dim =
      command
          ->add_option("--embedding-dim", gt_options->embedding_dimension,
                       "Ground-truth map, --detection-embeddings and --class-embedding: "
                       "dimension of the synthetic object embeddings (mcoo-synthetic-class-v1)")
          ->check(CLI::Range(1, 65536))
          ->capture_default_str();
  command
      ->add_option("--class-embedding", flags->class_embedding,
                   "Write the prototype vector of this class in the synthetic embedding model "
                   "to --out (a file) as a JSON array and render nothing: the query vector "
                   "that finds the class in --gt-map maps")
      ->type_name("CLASS")
      ->excludes(gt_map)
      ->excludes("--no-images");

  command->callback([&context, flags, options, gt_options, embedding_dim]() {
    if (embedding_dim->count() > 0 && flags->gt_map.empty() && flags->class_embedding.empty() &&
        !flags->detection_embeddings) {
      throw CLI::ValidationError("--embedding-dim",
                                 "requires --gt-map, --detection-embeddings or --class-embedding");
    }
    if (!flags->class_embedding.empty()) {
      WriteClassEmbedding(context, flags->class_embedding, gt_options->embedding_dimension,
                          flags->out);
      return;
    }
    synthetic::SynthOptions run = *options;
    run.out_dir = flags->out;
    run.write_images = !flags->no_images;
    run.write_perception = !flags->no_perception && !flags->no_images;
    if (flags->detection_embeddings) {
      run.perception.embeddings.dimension = gt_options->embedding_dimension;
      run.perception.embeddings.instance_spread = gt_options->embedding_spread;
    }
    if (flags->perfect) {
      run.perception.errors = synthetic::PerceptionErrorOptions::None();
    } else if (!flags->errors_path.empty()) {
      run.perception.errors = synthetic::ReadPerceptionErrorOptions(flags->errors_path);
    }
    if (!flags->gt_map.empty()) {
      gt_options->Check();  // before rendering: fail fast on bad options
      // Refuse a folder that is not a map before spending time on images.
      if (!MapStore::IsMap(flags->gt_map)) {
        std::error_code error;
        if (std::filesystem::exists(flags->gt_map, error) &&
            (!std::filesystem::is_directory(flags->gt_map, error) ||
             !std::filesystem::is_empty(flags->gt_map, error))) {
          ThrowInputError(flags->gt_map, "exists and is not an mcoo map (nor an empty folder)");
        }
      }
    }
    std::optional<ProgressBar> bar;
    if (run.write_images) {
      bar.emplace("synth", static_cast<size_t>(run.drive.frames), context.Err(),
                  context.stderr_is_terminal);
    }
    const synthetic::SynthSummary summary =
        synthetic::WriteSyntheticSequence(run, [&bar](int done, int) {
          if (bar) bar->Update(static_cast<size_t>(done));
        });
    if (bar) bar->Finish();
    std::optional<GtMapReport> gt;
    if (!flags->gt_map.empty()) gt = WriteGtMap(run, *gt_options, flags->gt_map);
    PrintSummary(context, run, summary, gt);
  });
}

}  // namespace mcoo::cli
