// OctoMap export: every map point is inserted as a ray from the position of
// the keyframe that observed it (its chunk's keyframe; the nearest keyframe
// for tile chunks), so the voxels along the ray become free and the end voxel
// occupied.

#include <fstream>
#include <limits>

#include <octomap/OcTree.h>

#include "graph/export/map_export.h"
#include "graph/util/error.h"
#include "graph/util/string_util.h"

namespace mcoo {
namespace {

// Writes a .bt file as OcTree::writeBinary does (same header, then the
// tree's binary data), without the library's progress output on stderr.
bool WriteBinaryTree(octomap::OcTree* tree, const std::string& path) {
  tree->toMaxLikelihood();
  tree->prune();
  std::ofstream file(path, std::ios::binary | std::ios::trunc);
  if (!file) return false;
  file << "# Octomap OcTree binary file\n"
       << "# (feel free to add / change comments, but leave the first line as it is!)\n#\n"
       << "id " << tree->getTreeType() << "\n"
       << "size " << tree->size() << "\n"
       << "res " << tree->getResolution() << "\n"
       << "data\n";
  tree->writeBinaryData(file);
  return static_cast<bool>(file);
}

std::optional<Eigen::Vector3d> NearestKeyframe(const std::vector<Eigen::Vector3d>& keyframes,
                                               const Eigen::Vector3d& point) {
  std::optional<Eigen::Vector3d> best;
  double best_distance = std::numeric_limits<double>::infinity();
  for (const Eigen::Vector3d& position : keyframes) {
    const double distance = (position - point).squaredNorm();
    if (distance < best_distance) {
      best_distance = distance;
      best = position;
    }
  }
  return best;
}

}  // namespace

ExportSummary ExportOctomap(const SceneGraph& graph, const std::string& path,
                            const ExportOptions& options) {
  const bool full = EndsWith(ToLower(path), ".ot");
  if (!full && !EndsWith(ToLower(path), ".bt")) {
    ThrowInputError(path, "an OctoMap export must end in .bt (binary) or .ot (full)");
  }
  if (!options.IncludesLayer(Layer::kPoint)) {
    ThrowInputError("--layer", "an OctoMap is built from map points, in the point layer");
  }
  std::vector<Eigen::Vector3d> keyframe_positions;
  for (NodeId id : graph.NodesOfType(NodeType::kKeyframe)) {
    keyframe_positions.push_back(
        graph.GetNode(id).As<KeyframeAttributes>().map_from_body.translation);
  }

  octomap::OcTree tree(options.octomap_resolution_m);
  ExportSummary summary;
  summary.path = path;
  summary.format = ExportFormat::kOctomap;
  for (const auto& [id, node] : graph.nodes()) {
    if (!node.Is<PointChunkAttributes>()) continue;
    const auto& chunk = node.As<PointChunkAttributes>();
    if (chunk.points.empty()) continue;
    std::optional<Eigen::Vector3d> origin;
    if (const Node* keyframe = graph.FindNode(chunk.keyframe);
        keyframe != nullptr && keyframe->Is<KeyframeAttributes>()) {
      origin = keyframe->As<KeyframeAttributes>().map_from_body.translation;
    } else if (node.Position()) {
      origin = NearestKeyframe(keyframe_positions, *node.Position());
    }
    if (!origin) {
      // No viewpoint: mark the end voxels only.
      for (const MapPoint& point : chunk.points) {
        tree.updateNode(
            octomap::point3d(point.position.x(), point.position.y(), point.position.z()), true);
      }
    } else {
      octomap::Pointcloud cloud;
      cloud.reserve(chunk.points.size());
      for (const MapPoint& point : chunk.points) {
        cloud.push_back(point.position.x(), point.position.y(), point.position.z());
      }
      tree.insertPointCloud(
          cloud,
          octomap::point3d(static_cast<float>(origin->x()), static_cast<float>(origin->y()),
                           static_cast<float>(origin->z())),
          options.octomap_max_range_m);
    }
    summary.points += chunk.points.size();
  }
  if (summary.points == 0) ThrowInputError("octomap export", "the map has no map points");
  tree.updateInnerOccupancy();
  const bool written = full ? tree.write(path) : WriteBinaryTree(&tree, path);
  if (!written) ThrowInputError(path, "cannot write the OctoMap export");
  for (auto it = tree.begin_leafs(), end = tree.end_leafs(); it != end; ++it) {
    if (tree.isNodeOccupied(*it)) {
      ++summary.occupied_voxels;
    } else {
      ++summary.free_voxels;
    }
  }
  return summary;
}

}  // namespace mcoo
