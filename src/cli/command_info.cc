// `mcoo info`: what a map holds at one version: layers, counts per node and
// edge type, sessions, bounds, embedding model and the version history size.

#include <cstdio>
#include <memory>
#include <ostream>
#include <string>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "cli/app.h"
#include "graph/scene/graph_summary.h"
#include "graph/store/map_store.h"
#include "graph/util/time_format.h"

namespace mcoo::cli {
namespace {

struct InfoFlags {
  std::string map;
  std::string version;
};

std::string FormatBytes(uint64_t bytes) {
  char buffer[64];
  if (bytes >= (1ULL << 20)) {
    std::snprintf(buffer, sizeof(buffer), "%.1f MiB", static_cast<double>(bytes) / (1 << 20));
  } else if (bytes >= 1024) {
    std::snprintf(buffer, sizeof(buffer), "%.1f KiB", static_cast<double>(bytes) / 1024);
  } else {
    std::snprintf(buffer, sizeof(buffer), "%llu B", static_cast<unsigned long long>(bytes));
  }
  return buffer;
}

std::string FormatPoint(const Eigen::Vector3d& p) {
  char buffer[96];
  std::snprintf(buffer, sizeof(buffer), "[%.2f, %.2f, %.2f]", p.x(), p.y(), p.z());
  return buffer;
}

void PrintHuman(std::ostream& out, const MapStore& store, const VersionInfo* version,
                const GraphSummary& summary, uint64_t disk_bytes) {
  out << "map         " << store.path() << " (format " << store.format_version() << ")\n";
  if (version == nullptr) {
    out << "version     none: the map is empty (nothing committed yet)\n";
    out << "disk        " << FormatBytes(disk_bytes) << "\n";
    return;
  }
  out << "version     " << version->version << " of " << store.latest_version() << ", "
      << FormatUtcTime(version->time_ns) << ", " << version->command;
  if (!version->session.empty()) out << ", session " << version->session;
  out << "\n";
  out << "embedding   "
      << (summary.embedding_model ? summary.embedding_model->ToString() : std::string("none"))
      << ", " << summary.embeddings << " vectors\n";
  out << "nodes       " << summary.node_count << "\n";
  for (int layer = 0; layer < kNumLayers; ++layer) {
    char head[64];
    std::snprintf(head, sizeof(head), "  %-9s %-8zu", LayerName(static_cast<Layer>(layer)).c_str(),
                  summary.layer_counts[layer]);
    out << head;
    std::string types;
    for (int i = 0; i < kNumNodeTypes; ++i) {
      const NodeType type = NodeTypeFromIndex(i);
      if (static_cast<int>(LayerOf(type)) != layer) continue;
      if (!types.empty()) types += ", ";
      types += NodeTypeName(type) + " " + std::to_string(summary.node_type_counts[i]);
    }
    out << "(" << types << ")\n";
  }
  out << "map points  " << summary.map_points << "\n";
  out << "edges       " << summary.edge_count;
  std::string edges;
  for (int i = 0; i < kNumEdgeTypes; ++i) {
    if (summary.edge_type_counts[i] == 0) continue;
    if (!edges.empty()) edges += ", ";
    edges += EdgeTypeName(EdgeTypeFromIndex(i)) + " " + std::to_string(summary.edge_type_counts[i]);
  }
  if (!edges.empty()) out << " (" << edges << ")";
  out << "\n";
  out << "sessions    " << summary.sessions.size() << "\n";
  for (const SessionSummary& session : summary.sessions) {
    out << "  " << (session.name.empty() ? std::string("(unnamed)") : session.name) << " ["
        << session.id << "]: " << session.keyframes << " keyframes, " << session.objects
        << " objects";
    if (session.keyframes > 0) {
      char span[64];
      std::snprintf(span, sizeof(span), ", %.1f s",
                    NsToSeconds(session.last_keyframe_ns - session.first_keyframe_ns));
      out << ", from " << FormatUtcTime(session.first_keyframe_ns) << span;
    }
    out << "\n";
  }
  if (summary.bounds) {
    out << "bounds      " << FormatPoint(summary.bounds->first) << " to "
        << FormatPoint(summary.bounds->second) << " m\n";
    // (There are core bounds whenever there are bounds.)
    if (summary.core_bounds != summary.bounds) {
      out << "  core      " << FormatPoint(summary.core_bounds->first) << " to "
          << FormatPoint(summary.core_bounds->second)
          << " m (keyframes, objects, roads; the points' 1st-99th percentiles)\n";
    }
  } else {
    out << "bounds      none\n";
  }
  out << "versions    " << store.latest_version() << " (mcoo log lists them)\n";
  out << "disk        " << FormatBytes(disk_bytes) << "\n";
}

}  // namespace

void RegisterInfoCommand(CLI::App& app, CommandContext& context) {
  auto flags = std::make_shared<InfoFlags>();
  CLI::App* command = app.add_subcommand(
      "info", "Summarize a map: layers, counts, sessions, bounds, embedding model, versions");
  AddCommonFlags(command, &context);
  command->add_option("--map", flags->map, "Map directory")->required();
  command->add_option("--version", flags->version, "Version to describe (default: the latest)");

  command->callback([flags, &context]() {
    const std::unique_ptr<MapStore> store = MapStore::Open(flags->map);
    const MapVersion latest = store->latest_version();
    std::optional<VersionInfo> version;
    SceneGraph graph;
    if (!flags->version.empty() || latest > 0) {
      const MapVersion chosen =
          flags->version.empty() ? latest : ParseMapVersion(flags->version, latest, "--version");
      version = store->GetVersionInfo(chosen);
      graph = store->Load(chosen);
    }
    const GraphSummary summary = SummarizeGraph(graph);
    const uint64_t disk_bytes = store->SizeOnDisk();
    if (context.json) {
      nlohmann::json json = summary.ToJson();
      json["map"] = store->path();
      json["format_version"] = store->format_version();
      json["latest_version"] = latest;
      json["version"] = version ? nlohmann::json(version->ToJson()) : nlohmann::json(nullptr);
      json["size_bytes"] = disk_bytes;
      context.PrintJson(json);
    } else {
      PrintHuman(context.Out(), *store, version ? &*version : nullptr, summary, disk_bytes);
    }
  });
}

}  // namespace mcoo::cli
