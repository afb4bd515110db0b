// mcoo synth: render the synthetic surround-view town to a native sequence folder.
#include <cstdio>
#include <iomanip>
#include <memory>
#include <sstream>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "cli/app.h"
#include "cli/progress.h"
#include "slam/rig/rig_presets.h"
#include "slam/synthetic/synthetic_sequence.h"

namespace mcoo::cli {
namespace {

using nlohmann::json;

std::string Fixed(double value, int precision) {
  std::ostringstream text;
  text << std::fixed << std::setprecision(precision) << value;
  return text.str();
}

std::string Percent(int64_t count, int64_t total) {
  return total > 0 ? Fixed(100.0 * static_cast<double>(count) / static_cast<double>(total), 1) + "%"
                   : "n/a";
}

std::string Plural(int64_t count, const std::string& word) {
  return std::to_string(count) + " " + word + (count == 1 ? "" : "s");
}

void PrintSummary(const CommandContext& context, const synthetic::SynthOptions& options,
                  const synthetic::SynthSummary& summary) {
  const synthetic::PerceptionStats& p = summary.perception;
  const synthetic::TrajectoryStats& t = summary.trajectory;
  if (context.json) {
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
                         {"truncated", p.truncated}}},
                       {"seconds", summary.seconds}});
    return;
  }
  std::ostream& out = context.Out();
  out << "wrote " << summary.out_dir.string() << ": " << Plural(summary.frames, "frame") << " x "
      << Plural(summary.cameras, "camera") << " (" << options.rig.preset << ", " << summary.width
      << "x" << summary.height << ")\n";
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
        << Percent(p.track_switches, p.track_continuations) << ", truncated "
        << Percent(p.truncated, p.border_touching) << " of border objects\n";
  }
  out << "  time: " << Fixed(summary.seconds, 1) << " s ("
      << Fixed(summary.seconds > 0 ? summary.frames / summary.seconds : 0.0, 1) << " frames/s)\n";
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
    bool perfect = false;
    bool no_perception = false;
  };
  auto flags = std::make_shared<Flags>();
  auto options = std::make_shared<synthetic::SynthOptions>();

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
  command->add_option("--frames", options->drive.frames, "Number of frames (at 10 Hz)")
      ->check(CLI::Range(1, 1000000))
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
                   "false_positive_rate, label_confusion_rate, track_switch_rate, "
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

  command->callback([&context, flags, options]() {
    synthetic::SynthOptions run = *options;
    run.out_dir = flags->out;
    run.write_perception = !flags->no_perception;
    if (flags->perfect) {
      run.perception.errors = synthetic::PerceptionErrorOptions::None();
    } else if (!flags->errors_path.empty()) {
      run.perception.errors = synthetic::ReadPerceptionErrorOptions(flags->errors_path);
    }
    ProgressBar bar("synth", static_cast<size_t>(run.drive.frames), context.Err(),
                    context.stderr_is_terminal);
    const synthetic::SynthSummary summary = synthetic::WriteSyntheticSequence(
        run, [&bar](int done, int) { bar.Update(static_cast<size_t>(done)); });
    bar.Finish();
    PrintSummary(context, run, summary);
  });
}

}  // namespace mcoo::cli
