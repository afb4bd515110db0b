// `mcoo export`: writes one version of a map to PLY, glTF (.glb), OctoMap,
// TUM/KITTI trajectories or node-link JSON (docs/map_format.md).

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "cli/app.h"
#include "graph/export/map_export.h"
#include "graph/store/map_store.h"
#include "graph/util/error.h"
#include "graph/util/string_util.h"

namespace mcoo::cli {
namespace {

// Raw flag values; numbers are parsed in the callback so that bad values get
// messages naming the flag.
struct ExportFlags {
  std::string map;
  std::string format;
  std::string out;
  std::string version;
  std::vector<std::string> layers;
  std::string session;
  bool ellipsoids = false;
  std::string resolution = "0.1";
  std::string max_range = "-1";
  std::string times;
  bool embeddings = false;
  bool points = false;
};

std::vector<Layer> ParseLayers(const std::vector<std::string>& values) {
  std::vector<Layer> layers;
  for (const std::string& value : values) {
    for (const std::string& name : Split(value, ',')) {
      const std::optional<Layer> layer = ParseLayer(ToLower(Trim(name)));
      if (!layer) {
        ThrowInputError("--layer",
                        "unknown layer '" + name + "' (expected root, road, object or point)");
      }
      layers.push_back(*layer);
    }
  }
  return layers;
}

double ParseNumber(const std::string& text, const std::string& flag) {
  const std::optional<double> value = ParseDouble(text);
  if (!value) ThrowInputError(flag, "must be a number, got '" + text + "'");
  return *value;
}

}  // namespace

void RegisterExportCommand(CLI::App& app, CommandContext& context) {
  auto flags = std::make_shared<ExportFlags>();
  CLI::App* command =
      app.add_subcommand("export", "Export a map to PLY, glTF, OctoMap, TUM/KITTI or JSON");
  AddCommonFlags(command, &context);
  command->add_option("--map", flags->map, "Map directory")->required();
  command->add_option("--format", flags->format, "ply, glb, octomap, tum, kitti or json")
      ->required();
  command->add_option("--out", flags->out, "Output file (.bt or .ot for octomap)")->required();
  command->add_option("--version", flags->version, "Map version (default: the latest)");
  command->add_option("--layer", flags->layers,
                      "Only these layers: root, road, object, point (repeat or comma-separate)");
  command->add_option("--session", flags->session,
                      "tum/kitti: the session (name or id) when the map has several");
  command->add_flag("--ellipsoids", flags->ellipsoids, "ply: also write object ellipsoid meshes");
  command->add_option("--resolution", flags->resolution, "octomap: voxel size in metres")
      ->capture_default_str();
  command
      ->add_option("--max-range", flags->max_range,
                   "octomap: longest ray in metres (<= 0: unlimited)")
      ->capture_default_str();
  command->add_option("--times", flags->times, "kitti: also write pose times (s) to this file");
  command->add_flag("--embeddings", flags->embeddings, "json: include embedding vectors");
  command->add_flag("--points", flags->points, "json: include the points of point chunks");

  command->callback([flags, &context]() {
    const ExportFormat format = ParseExportFormat(flags->format, "--format");
    ExportOptions options;
    options.layers = ParseLayers(flags->layers);
    options.session = flags->session;
    options.ply_ellipsoids = flags->ellipsoids;
    options.octomap_resolution_m = ParseNumber(flags->resolution, "--resolution");
    if (!(options.octomap_resolution_m > 0.0)) {
      ThrowInputError("--resolution", "must be > 0, got '" + flags->resolution + "'");
    }
    options.octomap_max_range_m = ParseNumber(flags->max_range, "--max-range");
    options.kitti_times_path = flags->times;
    options.json.embedding = flags->embeddings;
    options.json.points = flags->points;
    options.Check();

    const std::unique_ptr<MapStore> store = MapStore::Open(flags->map);
    const MapVersion latest = store->latest_version();
    if (latest == 0) ThrowInputError(flags->map, "the map is empty (nothing committed yet)");
    const MapVersion version =
        flags->version.empty() ? latest : ParseMapVersion(flags->version, latest, "--version");
    options.source_version = version;
    const SceneGraph graph = store->Load(version);
    ExportSummary summary = ExportMap(graph, format, flags->out, options);
    if (context.json) {
      nlohmann::json json = summary.ToJson();
      json["map"] = store->path();
      json["version"] = version;
      context.PrintJson(json);
      return;
    }
    std::ostream& out = context.Out();
    out << "wrote " << summary.path << " (" << ExportFormatName(format) << ", version " << version
        << ")";
    switch (format) {
      case ExportFormat::kPly:
        out << ": " << summary.points << " points, " << summary.objects << " ellipsoids";
        break;
      case ExportFormat::kGlb:
        out << ": " << summary.points << " points, " << summary.objects << " objects, "
            << summary.poses << " trajectory poses, " << summary.road_elements << " road elements";
        break;
      case ExportFormat::kOctomap:
        out << ": " << summary.points << " points, " << summary.occupied_voxels << " occupied and "
            << summary.free_voxels << " free leaves";
        break;
      case ExportFormat::kTum:
      case ExportFormat::kKitti:
        out << ": " << summary.poses << " poses";
        break;
      case ExportFormat::kJson:
        out << ": " << summary.nodes << " nodes, " << summary.edges << " edges";
        break;
    }
    out << "\n";
  });
}

}  // namespace mcoo::cli
