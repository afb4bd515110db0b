// mcoo rig: inspect and debug multi-camera calibrations.
#include <cmath>
#include <cstdio>
#include <iomanip>
#include <sstream>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "cli/app.h"
#include "graph/util/error.h"
#include "graph/util/string_util.h"
#include "slam/rig/rig_io.h"
#include "slam/rig/rig_presets.h"
#include "slam/rig/rig_report.h"
#include "slam/sequence/sequence.h"

namespace mcoo::cli {
namespace {

using nlohmann::json;

constexpr double kRadToDeg = 180.0 / 3.14159265358979323846;

json Vector(const Eigen::Vector3d& v) { return json::array({v.x(), v.y(), v.z()}); }

std::string FormatVector(const Eigen::Vector3d& v, int precision) {
  // Components that round to zero print as +0 (not -0.000 for -1e-17 or -0).
  const double zero = 0.5 * std::pow(10.0, -precision);
  const auto clean = [zero](double x) { return std::abs(x) < zero ? 0.0 : x; };
  std::ostringstream text;
  text << std::showpos << std::fixed << std::setprecision(precision) << "[" << clean(v.x()) << " "
       << clean(v.y()) << " " << clean(v.z()) << "]";
  return text.str();
}

// A direction in words for car/robot body frames (x forward, y left, z up).
std::string DescribeAxis(const Eigen::Vector3d& axis) {
  static const std::pair<Eigen::Vector3d, const char*> kNames[] = {
      {Eigen::Vector3d::UnitX(), "+x"}, {-Eigen::Vector3d::UnitX(), "-x"},
      {Eigen::Vector3d::UnitY(), "+y"}, {-Eigen::Vector3d::UnitY(), "-y"},
      {Eigen::Vector3d::UnitZ(), "+z"}, {-Eigen::Vector3d::UnitZ(), "-z"}};
  const char* best = "";
  double best_dot = -2.0;
  for (const auto& [direction, name] : kNames) {
    if (axis.dot(direction) > best_dot) {
      best_dot = axis.dot(direction);
      best = name;
    }
  }
  return std::string("~") + best;
}

// Any rig file LoadRig reads, or a sequence folder of any supported format
// (KITTI keeps its calibration in calib.txt plus the image sizes).
Rig LoadRigOrSequenceRig(const std::string& path) {
  if (std::filesystem::is_directory(path) && DetectSequenceFormat(path) == SequenceFormat::kKitti) {
    return OpenSequence(path)->rig();
  }
  return LoadRig(path);
}

const RigCamera& SelectCamera(const Rig& rig, const std::string& camera,
                              const std::string& source) {
  const std::optional<size_t> index = rig.FindCamera(camera);
  if (!index) {
    std::string names;
    for (const RigCamera& c : rig.cameras()) names += (names.empty() ? "" : ", ") + c.name;
    ThrowInputError("--camera", "no camera '" + camera + "' in " + source + " (cameras: " + names +
                                    "; or an index 0.." + std::to_string(rig.size() - 1) + ")");
  }
  return rig.camera(*index);
}

void PrintCheck(const CommandContext& context, const std::string& source, const Rig& rig,
                const RigReport& report) {
  if (context.json) {
    json document;
    document["rig"] = source;
    document["cameras"] = json::array();
    for (size_t i = 0; i < report.cameras.size(); ++i) {
      const CameraReport& c = report.cameras[i];
      const CameraModel& model = *rig.camera(i).model;
      document["cameras"].push_back({{"index", i},
                                     {"name", c.name},
                                     {"model", c.model},
                                     {"camera_model", ProjectionName(model.projection())},
                                     {"distortion_model", DistortionName(model.distortion())},
                                     {"intrinsics", model.intrinsics()},
                                     {"distortion_coeffs", model.distortion_coeffs()},
                                     {"resolution", {c.width, c.height}},
                                     {"horizontal_fov_deg", c.horizontal_fov_deg},
                                     {"vertical_fov_deg", c.vertical_fov_deg},
                                     {"max_fov_deg", c.max_fov_deg},
                                     {"solid_angle_sr", c.solid_angle_sr},
                                     {"optical_axis_in_body", Vector(c.optical_axis_in_body)},
                                     {"position_in_body", Vector(c.position_in_body)},
                                     {"masked_fraction", c.masked_fraction}});
    }
    document["pairs"] = json::array();
    for (const CameraPairReport& p : report.pairs) {
      document["pairs"].push_back(
          {{"cameras", {report.cameras[p.first].name, report.cameras[p.second].name}},
           {"baseline_m", p.baseline_m},
           {"axis_angle_deg", p.axis_angle_deg},
           {"overlap_sr", p.overlap_sr},
           {"overlap_fraction", p.overlap_fraction},
           {"overlapping", p.overlapping},
           {"metric_triangulation", p.metric_triangulation}});
    }
    document["body_up"] = rig.body_up() ? Vector(*rig.body_up()) : json(nullptr);
    document["sphere_coverage"] = report.sphere_coverage;
    document["has_metric_pair"] = report.has_metric_pair;
    document["warnings"] = report.warnings;
    context.PrintJson(document);
    return;
  }
  std::ostream& out = context.Out();
  out << "Rig " << source << ": " << rig.size() << (rig.size() == 1 ? " camera" : " cameras")
      << "\n";
  out << "Body up: "
      << (rig.body_up() ? FormatVector(*rig.body_up(), 3)
                        : std::string("not given (the object layer takes +z)"))
      << "\n\n";
  char line[512];
  std::snprintf(line, sizeof(line), "  %-3s %-12s %-20s %-10s %7s %7s %7s  %-22s %-10s %s\n", "#",
                "name", "model", "resolution", "hfov", "vfov", "fov", "optical axis (body)", "",
                "position (body, m)");
  out << line;
  for (size_t i = 0; i < report.cameras.size(); ++i) {
    const CameraReport& c = report.cameras[i];
    const std::string resolution = std::to_string(c.width) + "x" + std::to_string(c.height);
    std::snprintf(
        line, sizeof(line), "  %-3zu %-12s %-20s %-10s %6.1f° %6.1f° %6.1f°  %-22s %-10s %s\n", i,
        c.name.c_str(), c.model.c_str(), resolution.c_str(), c.horizontal_fov_deg,
        c.vertical_fov_deg, c.max_fov_deg, FormatVector(c.optical_axis_in_body, 2).c_str(),
        DescribeAxis(c.optical_axis_in_body).c_str(), FormatVector(c.position_in_body, 3).c_str());
    out << line;
    if (c.masked_fraction > 0) {
      out << "      mask ignores " << Fixed(100.0 * c.masked_fraction, 1) << "% of the pixels\n";
    }
  }
  if (!report.pairs.empty()) {
    out << "\nPairs:\n";
    std::snprintf(line, sizeof(line), "  %-26s %10s %10s %14s %8s  %s\n", "cameras", "baseline",
                  "axes", "overlap", "", "metric triangulation");
    out << line;
    for (const CameraPairReport& p : report.pairs) {
      const std::string names =
          report.cameras[p.first].name + " - " + report.cameras[p.second].name;
      std::snprintf(line, sizeof(line), "  %-26s %8.3f m %8.1f° %11.3f sr %6.1f%%  %s\n",
                    names.c_str(), p.baseline_m, p.axis_angle_deg, p.overlap_sr,
                    100.0 * p.overlap_fraction,
                    p.metric_triangulation ? "yes" : (p.overlapping ? "no (no baseline)" : "no"));
      out << line;
    }
  }
  out << "\nSphere coverage: " << Fixed(100.0 * report.sphere_coverage, 1)
      << "% of all directions\n";
  if (rig.size() > 1) {
    out << "Metric scale from overlapping cameras: " << (report.has_metric_pair ? "yes" : "no")
        << "\n";
  }
  for (const std::string& warning : report.warnings) out << "warning: " << warning << "\n";
}

}  // namespace

void RegisterRigCommand(CLI::App& app, CommandContext& context) {
  CLI::App* rig = app.add_subcommand(
      "rig", "Inspect a rig calibration: FOVs, overlaps, projection and unprojection");
  AddCommonFlags(rig, &context);
  rig->require_subcommand(1);

  struct Options {
    std::string rig_path;
    std::string camera;
    std::string point;
    std::string pixel;
    std::string out_path;
    int samples = 20000;
  };
  auto options = std::make_shared<Options>();
  const char* rig_help =
      "Rig calibration: Kalibr camchain/rig.yaml, EuRoC sensor.yaml, OpenCV YAML, or a "
      "sequence folder (native, EuRoC, KITTI)";

  CLI::App* check = rig->add_subcommand(
      "check", "Print each camera's model, FOV and axis, and each pair's baseline and overlap");
  AddCommonFlags(check, &context);
  check->add_option("--rig", options->rig_path, rig_help)->required();
  check
      ->add_option("--samples", options->samples,
                   "Directions sampled on the sphere for FOV and overlap")
      ->check(CLI::Range(100, 10000000));
  check->callback([&context, options]() {
    const Rig rig = LoadRigOrSequenceRig(options->rig_path);
    RigReportOptions report_options;
    report_options.sphere_samples = options->samples;
    PrintCheck(context, options->rig_path, rig, ComputeRigReport(rig, report_options));
  });

  CLI::App* project =
      rig->add_subcommand("project", "Project a 3D point (in the camera frame) to a pixel");
  AddCommonFlags(project, &context);
  project->add_option("--rig", options->rig_path, rig_help)->required();
  project->add_option("--camera", options->camera, "Camera name or index")->required();
  project->add_option("--point", options->point, "X,Y,Z in the camera frame (e.g. --point=-1,0,2)")
      ->required();
  project->callback([&context, options]() {
    const Rig rig = LoadRigOrSequenceRig(options->rig_path);
    const RigCamera& camera = SelectCamera(rig, options->camera, options->rig_path);
    const std::vector<double> xyz = ParseNumberList(options->point, 3, "--point");
    const Eigen::Vector3d point(xyz[0], xyz[1], xyz[2]);
    Eigen::Matrix<double, 2, 3> jacobian;
    const auto pixel = camera.model->ProjectWithJacobian(point, &jacobian);
    const double incidence_deg = CameraModel::IncidenceAngle(point) * kRadToDeg;
    if (context.json) {
      if (!pixel) {
        context.PrintJson({{"valid", false}, {"incidence_deg", incidence_deg}});
      } else {
        context.PrintJson({{"valid", true},
                           {"pixel", {(*pixel)(0), (*pixel)(1)}},
                           {"in_image", camera.model->InImage(*pixel)},
                           {"incidence_deg", incidence_deg},
                           {"jacobian",
                            {{jacobian(0, 0), jacobian(0, 1), jacobian(0, 2)},
                             {jacobian(1, 0), jacobian(1, 1), jacobian(1, 2)}}}});
      }
      return;
    }
    std::ostream& out = context.Out();
    if (!pixel) {
      out << "not projectable: the point is " << Fixed(incidence_deg, 2)
          << "° off the optical axis; " << camera.model->Name() << " camera '" << camera.name
          << "' is valid up to " << Fixed(camera.model->MaxIncidenceAngle() * kRadToDeg, 2)
          << "°\n";
      return;
    }
    out << "pixel " << Fixed((*pixel)(0), 4) << " " << Fixed((*pixel)(1), 4)
        << (camera.model->InImage(*pixel) ? "" : "  (outside the image)") << "\n";
    out << "incidence " << Fixed(incidence_deg, 3) << "°\n";
  });

  CLI::App* unproject =
      rig->add_subcommand("unproject", "Unproject a pixel to a unit bearing in the camera frame");
  AddCommonFlags(unproject, &context);
  unproject->add_option("--rig", options->rig_path, rig_help)->required();
  unproject->add_option("--camera", options->camera, "Camera name or index")->required();
  unproject->add_option("--pixel", options->pixel, "U,V in pixels")->required();
  unproject->callback([&context, options]() {
    const Rig rig = LoadRigOrSequenceRig(options->rig_path);
    const RigCamera& camera = SelectCamera(rig, options->camera, options->rig_path);
    const std::vector<double> uv = ParseNumberList(options->pixel, 2, "--pixel");
    const Eigen::Vector2d pixel(uv[0], uv[1]);
    const auto bearing = camera.model->Unproject(pixel);
    if (context.json) {
      if (!bearing) {
        context.PrintJson({{"valid", false}, {"in_image", camera.model->InImage(pixel)}});
      } else {
        const Eigen::Vector3d in_body = camera.body_from_cam.rotation * *bearing;
        context.PrintJson({{"valid", true},
                           {"bearing", Vector(*bearing)},
                           {"bearing_in_body", Vector(in_body)},
                           {"in_image", camera.model->InImage(pixel)},
                           {"incidence_deg", CameraModel::IncidenceAngle(*bearing) * kRadToDeg}});
      }
      return;
    }
    std::ostream& out = context.Out();
    if (!bearing) {
      out << "not unprojectable: pixel lies outside the valid image of the " << camera.model->Name()
          << " model\n";
      return;
    }
    out << "bearing " << FormatVector(*bearing, 6) << "  (incidence "
        << Fixed(CameraModel::IncidenceAngle(*bearing) * kRadToDeg, 3) << "°)\n";
    out << "in body " << FormatVector(camera.body_from_cam.rotation * *bearing, 6) << "\n";
  });

  auto preset_options = std::make_shared<RigPresetOptions>();
  CLI::App* preset = rig->add_subcommand(
      "preset", "Write a built-in rig (surround4, surround6, stereo, mono) as rig.yaml");
  AddCommonFlags(preset, &context);
  preset->add_option("name", preset_options->preset, "surround4 | surround6 | stereo | mono")
      ->required();
  preset->add_option("--out", options->out_path, "Output rig.yaml")->required();
  preset->add_option("--model", preset_options->model,
                     "Lens model: mei | kb | ds | eucm | pinhole (default: mei for surround, "
                     "pinhole otherwise)");
  preset->add_option("--width", preset_options->width, "Image width in pixels");
  preset->add_option("--height", preset_options->height, "Image height in pixels");
  preset->add_option("--fov", preset_options->horizontal_fov_deg,
                     "Horizontal FOV per camera in degrees (default per preset)");
  preset->add_option("--cameras", preset_options->camera_count,
                     "Camera count for surround presets (spread evenly in yaw)");
  preset->add_option("--baseline", preset_options->stereo_baseline_m, "Stereo baseline in metres");
  preset->callback([&context, options, preset_options]() {
    const Rig rig = MakeRigPreset(*preset_options);
    WriteRigYaml(rig, options->out_path);
    if (context.json) {
      context.PrintJson({{"rig", options->out_path},
                         {"preset", preset_options->preset},
                         {"cameras", rig.size()}});
    } else {
      context.Out() << "wrote " << options->out_path << " (" << preset_options->preset << ", "
                    << rig.size() << " cameras, " << rig.camera(0).model->Name() << ")\n";
    }
  });

  CLI::App* convert = rig->add_subcommand(
      "convert", "Read any supported calibration and write it as mcoo rig.yaml");
  AddCommonFlags(convert, &context);
  convert->add_option("--rig", options->rig_path, rig_help)->required();
  convert->add_option("--out", options->out_path, "Output rig.yaml")->required();
  convert->callback([&context, options]() {
    const Rig rig = LoadRigOrSequenceRig(options->rig_path);
    WriteRigYaml(rig, options->out_path);
    if (context.json) {
      context.PrintJson({{"rig", options->out_path}, {"cameras", rig.size()}});
    } else {
      context.Out() << "wrote " << options->out_path << " (" << rig.size() << " cameras)\n";
    }
  });
}

}  // namespace mcoo::cli
