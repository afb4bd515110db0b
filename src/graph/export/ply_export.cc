// Binary little-endian PLY of the map points, optionally with the objects'
// ellipsoids as triangle meshes.

#include <cstring>
#include <fstream>
#include <map>
#include <set>

#include "graph/export/map_export.h"
#include "graph/util/error.h"

namespace mcoo {
namespace {

#pragma pack(push, 1)
// One PLY vertex: x y z (float), red green blue (uchar), label (int),
// node_id (double: ids are below 2^53, so a double holds them exactly and
// every PLY reader knows the type, unlike 64-bit integers).
struct PlyVertex {
  float x, y, z;
  uint8_t red, green, blue;
  int32_t label;
  double node_id;
};
struct PlyFace {
  uint8_t count;
  int32_t indices[3];
};
#pragma pack(pop)
static_assert(sizeof(PlyVertex) == 27, "packed PLY vertex");
static_assert(sizeof(PlyFace) == 13, "packed PLY face");

}  // namespace

ExportSummary ExportPly(const SceneGraph& graph, const std::string& path,
                        const ExportOptions& options) {
  const bool with_points = options.IncludesLayer(Layer::kPoint);
  const bool with_ellipsoids = options.ply_ellipsoids && options.IncludesLayer(Layer::kObject);
  // One label table for the file: every label of points and objects, sorted.
  std::set<std::string> label_set;
  for (const auto& [id, node] : graph.nodes()) {
    if (with_points && node.Is<PointChunkAttributes>()) {
      for (const std::string& label : node.As<PointChunkAttributes>().labels) {
        label_set.insert(label);
      }
    } else if (with_ellipsoids && node.Is<ObjectAttributes>()) {
      label_set.insert(node.As<ObjectAttributes>().label);
    }
  }
  std::map<std::string, int32_t> label_index;
  for (const std::string& label : label_set) {
    label_index.emplace(label, static_cast<int32_t>(label_index.size()));
  }

  std::vector<PlyVertex> vertices;
  std::vector<PlyFace> faces;
  ExportSummary summary;
  summary.path = path;
  summary.format = ExportFormat::kPly;
  if (with_points) {
    for (const auto& [id, node] : graph.nodes()) {
      if (!node.Is<PointChunkAttributes>()) continue;
      const auto& chunk = node.As<PointChunkAttributes>();
      for (const MapPoint& point : chunk.points) {
        const std::string& label = chunk.LabelOf(point);
        vertices.push_back({point.position.x(), point.position.y(), point.position.z(),
                            point.rgb[0], point.rgb[1], point.rgb[2],
                            point.label == MapPoint::kNoLabel ? -1 : label_index.at(label),
                            static_cast<double>(point.segment)});
      }
    }
    summary.points = vertices.size();
  }
  if (with_ellipsoids) {
    for (const auto& [id, node] : graph.nodes()) {
      if (!node.Is<ObjectAttributes>()) continue;
      const auto& object = node.As<ObjectAttributes>();
      const TriangleMesh mesh =
          EllipsoidMesh(object, options.ellipsoid_rings, options.ellipsoid_segments);
      const auto colour = LabelColor(object.label);
      const int32_t first = static_cast<int32_t>(vertices.size());
      for (const Eigen::Vector3f& v : mesh.vertices) {
        vertices.push_back({v.x(), v.y(), v.z(), colour[0], colour[1], colour[2],
                            label_index.at(object.label), static_cast<double>(id)});
      }
      for (const auto& triangle : mesh.triangles) {
        faces.push_back(
            {3,
             {first + static_cast<int32_t>(triangle[0]), first + static_cast<int32_t>(triangle[1]),
              first + static_cast<int32_t>(triangle[2])}});
      }
      ++summary.objects;
    }
  }

  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) ThrowInputError(path, "cannot write the PLY export");
  out << "ply\n"
      << "format binary_little_endian 1.0\n"
      << "comment mcoo map export: points (node_id = segment) and ellipsoids (node_id = object)\n";
  for (const auto& [label, index] : label_index) {
    out << "comment label " << index << " " << label << "\n";
  }
  out << "element vertex " << vertices.size() << "\n"
      << "property float x\nproperty float y\nproperty float z\n"
      << "property uchar red\nproperty uchar green\nproperty uchar blue\n"
      << "property int label\n"
      << "property double node_id\n";
  if (!faces.empty()) {
    out << "element face " << faces.size() << "\n"
        << "property list uchar int vertex_indices\n";
  }
  out << "end_header\n";
  out.write(reinterpret_cast<const char*>(vertices.data()),
            static_cast<std::streamsize>(vertices.size() * sizeof(PlyVertex)));
  out.write(reinterpret_cast<const char*>(faces.data()),
            static_cast<std::streamsize>(faces.size() * sizeof(PlyFace)));
  if (!out) ThrowInputError(path, "cannot write the PLY export");
  return summary;
}

}  // namespace mcoo
