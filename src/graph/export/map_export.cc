#include "graph/export/map_export.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <map>
#include <set>

#include "graph/util/error.h"
#include "graph/util/string_util.h"

namespace mcoo {
namespace {

constexpr double kPi = 3.14159265358979323846;

}  // namespace

std::string ExportFormatName(ExportFormat format) {
  switch (format) {
    case ExportFormat::kPly:
      return "ply";
    case ExportFormat::kGlb:
      return "glb";
    case ExportFormat::kOctomap:
      return "octomap";
    case ExportFormat::kTum:
      return "tum";
    case ExportFormat::kKitti:
      return "kitti";
    case ExportFormat::kJson:
      return "json";
  }
  return "json";
}

ExportFormat ParseExportFormat(std::string_view name, const std::string& what) {
  const std::string lower = ToLower(name);
  for (ExportFormat format : {ExportFormat::kPly, ExportFormat::kGlb, ExportFormat::kOctomap,
                              ExportFormat::kTum, ExportFormat::kKitti, ExportFormat::kJson}) {
    if (lower == ExportFormatName(format)) return format;
  }
  ThrowInputError(what, "unknown export format '" + std::string(name) +
                            "' (expected ply, glb, octomap, tum, kitti or json)");
}

void ExportOptions::Check() const {
  if (ellipsoid_rings < 2) ThrowInputError("ExportOptions.ellipsoid_rings", "must be >= 2");
  if (ellipsoid_segments < 3) ThrowInputError("ExportOptions.ellipsoid_segments", "must be >= 3");
  if (!(octomap_resolution_m > 0.0) || !std::isfinite(octomap_resolution_m)) {
    ThrowInputError("ExportOptions.octomap_resolution_m", "must be a finite number > 0");
  }
  if (!std::isfinite(octomap_max_range_m)) {
    ThrowInputError("ExportOptions.octomap_max_range_m", "must be finite");
  }
}

bool ExportOptions::IncludesLayer(Layer layer) const {
  return layers.empty() || std::find(layers.begin(), layers.end(), layer) != layers.end();
}

nlohmann::json ExportSummary::ToJson() const {
  return {{"path", path},
          {"format", ExportFormatName(format)},
          {"points", points},
          {"objects", objects},
          {"poses", poses},
          {"nodes", nodes},
          {"edges", edges},
          {"road_elements", road_elements},
          {"occupied_voxels", occupied_voxels},
          {"free_voxels", free_voxels}};
}

ExportSummary ExportMap(const SceneGraph& graph, ExportFormat format, const std::string& path,
                        const ExportOptions& options) {
  options.Check();
  switch (format) {
    case ExportFormat::kPly:
      return ExportPly(graph, path, options);
    case ExportFormat::kGlb:
      return ExportGlb(graph, path, options);
    case ExportFormat::kOctomap:
      return ExportOctomap(graph, path, options);
    case ExportFormat::kTum:
      return ExportTrajectory(graph, TrajectoryFormat::kTum, path, options);
    case ExportFormat::kKitti:
      return ExportTrajectory(graph, TrajectoryFormat::kKitti, path, options);
    case ExportFormat::kJson:
      return ExportNodeLinkJson(graph, path, options);
  }
  return {};
}

std::array<uint8_t, 3> LabelColor(const std::string& label) {
  // A fixed palette (Tableau-like) indexed by an FNV-1a hash of the label.
  static constexpr std::array<std::array<uint8_t, 3>, 12> kPalette = {{{31, 119, 180},
                                                                       {255, 127, 14},
                                                                       {44, 160, 44},
                                                                       {214, 39, 40},
                                                                       {148, 103, 189},
                                                                       {140, 86, 75},
                                                                       {227, 119, 194},
                                                                       {127, 127, 127},
                                                                       {188, 189, 34},
                                                                       {23, 190, 207},
                                                                       {255, 187, 120},
                                                                       {152, 223, 138}}};
  uint32_t hash = 2166136261u;
  for (unsigned char c : label) {
    hash ^= c;
    hash *= 16777619u;
  }
  return kPalette[hash % kPalette.size()];
}

TriangleMesh EllipsoidMesh(const ObjectAttributes& object, int rings, int segments) {
  TriangleMesh mesh;
  const Eigen::Matrix3d rotation = object.rotation.normalized().toRotationMatrix();
  const auto add_vertex = [&](const Eigen::Vector3d& unit) {
    const Eigen::Vector3d local = unit.cwiseProduct(object.semi_axes);
    mesh.vertices.push_back((rotation * local + object.center).cast<float>());
  };
  add_vertex(Eigen::Vector3d(0, 0, 1));
  for (int ring = 1; ring < rings; ++ring) {
    const double polar = kPi * ring / rings;
    for (int s = 0; s < segments; ++s) {
      const double azimuth = 2.0 * kPi * s / segments;
      add_vertex(Eigen::Vector3d(std::sin(polar) * std::cos(azimuth),
                                 std::sin(polar) * std::sin(azimuth), std::cos(polar)));
    }
  }
  add_vertex(Eigen::Vector3d(0, 0, -1));
  const uint32_t south = static_cast<uint32_t>(mesh.vertices.size() - 1);
  const auto ring_vertex = [&](int ring, int s) {
    return static_cast<uint32_t>(1 + (ring - 1) * segments + (s % segments));
  };
  for (int s = 0; s < segments; ++s) {
    mesh.triangles.push_back({0, ring_vertex(1, s), ring_vertex(1, s + 1)});
  }
  for (int ring = 1; ring + 1 < rings; ++ring) {
    for (int s = 0; s < segments; ++s) {
      const uint32_t a = ring_vertex(ring, s);
      const uint32_t b = ring_vertex(ring, s + 1);
      const uint32_t c = ring_vertex(ring + 1, s);
      const uint32_t d = ring_vertex(ring + 1, s + 1);
      mesh.triangles.push_back({a, c, d});
      mesh.triangles.push_back({a, d, b});
    }
  }
  for (int s = 0; s < segments; ++s) {
    mesh.triangles.push_back({south, ring_vertex(rings - 1, s + 1), ring_vertex(rings - 1, s)});
  }
  return mesh;
}

Trajectory KeyframeTrajectory(const SceneGraph& graph, const std::string& session) {
  // Sessions that own keyframes, by id; names from the session nodes.
  std::map<NodeId, std::string> sessions;
  for (NodeId id : graph.NodesOfType(NodeType::kKeyframe)) {
    const NodeId owner = graph.GetNode(id).As<KeyframeAttributes>().session;
    const Node* node = graph.FindNode(owner);
    sessions[owner] = node != nullptr && node->Is<SessionAttributes>()
                          ? node->As<SessionAttributes>().name
                          : std::string();
  }
  if (sessions.empty()) ThrowInputError("trajectory export", "the map has no keyframes");
  const auto describe = [&]() {
    std::string text;
    for (const auto& [id, name] : sessions) {
      if (!text.empty()) text += ", ";
      text += name.empty() ? std::to_string(id) : name + " (" + std::to_string(id) + ")";
    }
    return text;
  };
  NodeId chosen = kInvalidNodeId;
  if (session.empty()) {
    if (sessions.size() > 1) {
      ThrowInputError("trajectory export",
                      "the map holds " + std::to_string(sessions.size()) +
                          " sessions; choose one with --session: " + describe());
    }
    chosen = sessions.begin()->first;
  } else {
    bool found = false;
    for (const auto& [id, name] : sessions) {
      if (name == session || std::to_string(id) == session) {
        chosen = id;
        found = true;
        break;
      }
    }
    if (!found) {
      ThrowInputError("--session",
                      "no session '" + session + "' with keyframes (sessions: " + describe() + ")");
    }
  }
  Trajectory trajectory;
  trajectory.source = sessions[chosen].empty() ? std::to_string(chosen) : sessions[chosen];
  for (NodeId id : graph.NodesOfType(NodeType::kKeyframe)) {
    const auto& keyframe = graph.GetNode(id).As<KeyframeAttributes>();
    if (keyframe.session != chosen) continue;
    trajectory.poses.push_back({keyframe.timestamp_ns, keyframe.map_from_body});
  }
  std::stable_sort(
      trajectory.poses.begin(), trajectory.poses.end(),
      [](const StampedPose& a, const StampedPose& b) { return a.timestamp_ns < b.timestamp_ns; });
  return trajectory;
}

ExportSummary ExportTrajectory(const SceneGraph& graph, TrajectoryFormat format,
                               const std::string& path, const ExportOptions& options) {
  if (!options.IncludesLayer(Layer::kPoint)) {
    ThrowInputError("--layer", "trajectories come from keyframes, in the point layer");
  }
  const Trajectory trajectory = KeyframeTrajectory(graph, options.session);
  WriteTrajectory(path, trajectory, format);
  if (format == TrajectoryFormat::kKitti && !options.kitti_times_path.empty()) {
    std::ofstream times(options.kitti_times_path);
    WriteTimestamps(times, trajectory);
    if (!times) ThrowInputError(options.kitti_times_path, "cannot write the times file");
  }
  ExportSummary summary;
  summary.path = path;
  summary.format = format == TrajectoryFormat::kKitti ? ExportFormat::kKitti : ExportFormat::kTum;
  summary.poses = trajectory.size();
  return summary;
}

nlohmann::json NodeLinkJson(const SceneGraph& graph, const ExportOptions& options) {
  nlohmann::json layers = nlohmann::json::array();
  for (int i = 0; i < kNumLayers; ++i) {
    layers.push_back({{"id", i}, {"name", LayerName(static_cast<Layer>(i))}});
  }
  nlohmann::json header = {
      {"format", "mcoo-scene-graph"}, {"format_version", 1}, {"frame", "map"}, {"layers", layers}};
  if (options.source_version != 0) header["version"] = options.source_version;
  header["embedding_model"] =
      graph.embedding_model() ? nlohmann::json{{"name", graph.embedding_model()->name},
                                               {"dimension", graph.embedding_model()->dimension}}
                              : nlohmann::json(nullptr);
  nlohmann::json nodes = nlohmann::json::array();
  for (const auto& [id, node] : graph.nodes()) {
    if (!options.IncludesLayer(node.layer())) continue;
    nodes.push_back(NodeToJson(node, options.json));
  }
  nlohmann::json edges = nlohmann::json::array();
  for (const auto& [key, edge] : graph.edges()) {
    if (!options.IncludesLayer(graph.GetNode(key.source).layer()) ||
        !options.IncludesLayer(graph.GetNode(key.target).layer())) {
      continue;
    }
    edges.push_back(EdgeToJson(edge));
  }
  return {{"directed", true},
          {"multigraph", true},
          {"graph", header},
          {"nodes", std::move(nodes)},
          {"edges", std::move(edges)}};
}

ExportSummary ExportNodeLinkJson(const SceneGraph& graph, const std::string& path,
                                 const ExportOptions& options) {
  const nlohmann::json document = NodeLinkJson(graph, options);
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) ThrowInputError(path, "cannot write the JSON export");
  out << document.dump() << "\n";
  if (!out) ThrowInputError(path, "cannot write the JSON export");
  ExportSummary summary;
  summary.path = path;
  summary.format = ExportFormat::kJson;
  summary.nodes = document["nodes"].size();
  summary.edges = document["edges"].size();
  for (const nlohmann::json& node : document["nodes"]) {
    if (node["type"] == "object") ++summary.objects;
  }
  return summary;
}

}  // namespace mcoo
