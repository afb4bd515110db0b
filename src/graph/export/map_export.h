#pragma once

// Exporters from a scene graph to files other tools read (formats described
// in docs/map_format.md):
//   ply      binary PLY: map points (colour, label, segment) [+ ellipsoid meshes]
//   glb      binary glTF 2.0: points, ellipsoids coloured by class, trajectories
//            as line strips, the road graph as lines; node ids in extras
//   octomap  OctoMap .bt (max-likelihood) or .ot (full probabilities), map
//            points inserted as rays from their keyframe's position
//   tum      keyframe trajectory of one session, TUM text
//   kitti    the same as KITTI 3x4 matrices (times optionally in a side file)
//   json     node-link JSON of the graph (Spark-DSG-like)

#include <array>
#include <cstddef>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "graph/scene/node_json.h"
#include "graph/scene/scene_graph.h"
#include "graph/trajectory/trajectory_io.h"

namespace mcoo {

enum class ExportFormat { kPly, kGlb, kOctomap, kTum, kKitti, kJson };

// "ply", "glb", "octomap", "tum", "kitti", "json".
std::string ExportFormatName(ExportFormat format);
// Throws InputError naming `what` for an unknown name.
ExportFormat ParseExportFormat(std::string_view name, const std::string& what);

struct ExportOptions {
  // Layers to export; empty: all. Edges are kept when both ends are kept.
  std::vector<Layer> layers;
  // PLY: also write objects as triangle meshes of their ellipsoids.
  bool ply_ellipsoids = false;
  // Ellipsoid tessellation (PLY and glTF): rings from pole to pole (>= 2)
  // and segments around (>= 3).
  int ellipsoid_rings = 8;
  int ellipsoid_segments = 16;
  // OctoMap voxel size in metres (> 0).
  double octomap_resolution_m = 0.1;
  // OctoMap: rays longer than this are cut (free space only up to it);
  // <= 0: no limit.
  double octomap_max_range_m = -1.0;
  // TUM/KITTI: the session to export (name or id); "" works when the map
  // holds one session.
  std::string session;
  // KITTI: also write one time (s) per pose to this file ("" for none).
  std::string kitti_times_path;
  // JSON: include embeddings and the points of point chunks.
  NodeJsonOptions json;
  // JSON: map version recorded in the "graph" header (0: not given).
  uint64_t source_version = 0;

  // Throws InputError naming the violated constraint.
  void Check() const;
  bool IncludesLayer(Layer layer) const;
};

// What an export wrote, for the CLI summary.
struct ExportSummary {
  std::string path;
  ExportFormat format = ExportFormat::kJson;
  size_t points = 0;
  size_t objects = 0;
  size_t poses = 0;
  size_t nodes = 0;
  size_t edges = 0;
  size_t road_elements = 0;
  size_t occupied_voxels = 0;
  size_t free_voxels = 0;

  nlohmann::json ToJson() const;
};

// Writes `graph` to `path` in `format`. Throws InputError when the file
// cannot be written or the graph lacks what the format needs (no keyframes
// for a trajectory, no points for OctoMap, several sessions without
// options.session).
ExportSummary ExportMap(const SceneGraph& graph, ExportFormat format, const std::string& path,
                        const ExportOptions& options = {});

// The individual exporters behind ExportMap.
ExportSummary ExportPly(const SceneGraph& graph, const std::string& path,
                        const ExportOptions& options);
ExportSummary ExportGlb(const SceneGraph& graph, const std::string& path,
                        const ExportOptions& options);
// The extension of `path` picks the flavour: .bt or .ot.
ExportSummary ExportOctomap(const SceneGraph& graph, const std::string& path,
                            const ExportOptions& options);
ExportSummary ExportTrajectory(const SceneGraph& graph, TrajectoryFormat format,
                               const std::string& path, const ExportOptions& options);
ExportSummary ExportNodeLinkJson(const SceneGraph& graph, const std::string& path,
                                 const ExportOptions& options);

// The node-link document: {"directed", "multigraph", "graph": {...},
// "nodes": [...], "edges": [...]}.
nlohmann::json NodeLinkJson(const SceneGraph& graph, const ExportOptions& options = {});

// The keyframe trajectory (map_from_body, time order) of a session chosen by
// name or id; `session` "" picks the only session. Throws InputError naming
// the sessions when the choice is missing or ambiguous.
Trajectory KeyframeTrajectory(const SceneGraph& graph, const std::string& session);

// A stable colour per class label (the same label always gets the same
// colour, in every export).
std::array<uint8_t, 3> LabelColor(const std::string& label);

// Vertices and triangles of an ellipsoid (map frame).
struct TriangleMesh {
  std::vector<Eigen::Vector3f> vertices;
  std::vector<std::array<uint32_t, 3>> triangles;
};
TriangleMesh EllipsoidMesh(const ObjectAttributes& object, int rings, int segments);

}  // namespace mcoo
