// Binary glTF 2.0 (.glb) through tinygltf: map points, ellipsoids coloured by
// class, keyframe trajectories as line strips, the road graph as lines. Every
// glTF node made from a graph node carries the id in its extras.

#include <cmath>
#include <cstring>
#include <limits>
#include <map>

#include <tiny_gltf.h>

#include "graph/export/map_export.h"
#include "graph/util/error.h"

namespace mcoo {
namespace {

// Collects geometry into one buffer and appends glTF objects.
class GltfBuilder {
 public:
  GltfBuilder() {
    model_.asset.version = "2.0";
    model_.asset.generator = "mcoo";
    model_.buffers.emplace_back();
    model_.scenes.emplace_back();
    model_.defaultScene = 0;
    // The map frame is z-up; glTF is y-up: the root node turns z into y.
    tinygltf::Node root;
    root.name = "map";
    const double half = std::sqrt(0.5);
    root.rotation = {-half, 0.0, 0.0, half};
    model_.nodes.push_back(root);
    model_.scenes[0].nodes.push_back(0);
  }

  // Adds float VEC3 data; POSITION accessors need min and max.
  int AddVec3(const std::vector<Eigen::Vector3f>& values, bool with_bounds) {
    const int view = AddView(values.data(), values.size() * sizeof(Eigen::Vector3f),
                             TINYGLTF_TARGET_ARRAY_BUFFER);
    tinygltf::Accessor accessor;
    accessor.bufferView = view;
    accessor.componentType = TINYGLTF_COMPONENT_TYPE_FLOAT;
    accessor.type = TINYGLTF_TYPE_VEC3;
    accessor.count = values.size();
    if (with_bounds && !values.empty()) {
      Eigen::Vector3f low = values.front();
      Eigen::Vector3f high = values.front();
      for (const Eigen::Vector3f& v : values) {
        low = low.cwiseMin(v);
        high = high.cwiseMax(v);
      }
      accessor.minValues = {low.x(), low.y(), low.z()};
      accessor.maxValues = {high.x(), high.y(), high.z()};
    }
    model_.accessors.push_back(accessor);
    return static_cast<int>(model_.accessors.size() - 1);
  }

  // RGBA8 colours (4 bytes keep vertex attributes 4-byte aligned).
  int AddColors(const std::vector<std::array<uint8_t, 4>>& colors) {
    const int view = AddView(colors.data(), colors.size() * 4, TINYGLTF_TARGET_ARRAY_BUFFER);
    tinygltf::Accessor accessor;
    accessor.bufferView = view;
    accessor.componentType = TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE;
    accessor.normalized = true;
    accessor.type = TINYGLTF_TYPE_VEC4;
    accessor.count = colors.size();
    model_.accessors.push_back(accessor);
    return static_cast<int>(model_.accessors.size() - 1);
  }

  int AddIndices(const std::vector<uint32_t>& indices) {
    const int view = AddView(indices.data(), indices.size() * sizeof(uint32_t),
                             TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER);
    tinygltf::Accessor accessor;
    accessor.bufferView = view;
    accessor.componentType = TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT;
    accessor.type = TINYGLTF_TYPE_SCALAR;
    accessor.count = indices.size();
    model_.accessors.push_back(accessor);
    return static_cast<int>(model_.accessors.size() - 1);
  }

  int AddMaterial(const std::string& name, const std::array<uint8_t, 3>& rgb, bool unlit_like) {
    tinygltf::Material material;
    material.name = name;
    material.pbrMetallicRoughness.baseColorFactor = {rgb[0] / 255.0, rgb[1] / 255.0, rgb[2] / 255.0,
                                                     1.0};
    material.pbrMetallicRoughness.metallicFactor = 0.0;
    material.pbrMetallicRoughness.roughnessFactor = unlit_like ? 1.0 : 0.8;
    model_.materials.push_back(material);
    return static_cast<int>(model_.materials.size() - 1);
  }

  int AddMesh(const std::string& name, tinygltf::Primitive primitive) {
    tinygltf::Mesh mesh;
    mesh.name = name;
    mesh.primitives.push_back(std::move(primitive));
    model_.meshes.push_back(mesh);
    return static_cast<int>(model_.meshes.size() - 1);
  }

  // Adds a child of the root node; returns its index.
  int AddNode(tinygltf::Node node) {
    model_.nodes.push_back(std::move(node));
    const int index = static_cast<int>(model_.nodes.size() - 1);
    model_.nodes[0].children.push_back(index);
    return index;
  }

  void Write(const std::string& path) {
    tinygltf::TinyGLTF writer;
    if (!writer.WriteGltfSceneToFile(&model_, path, true, true, false, true)) {
      ThrowInputError(path, "cannot write the glTF export");
    }
  }

  size_t node_count() const { return model_.nodes.size(); }

 private:
  int AddView(const void* data, size_t bytes, int target) {
    std::vector<unsigned char>& buffer = model_.buffers[0].data;
    while (buffer.size() % 4 != 0) buffer.push_back(0);
    tinygltf::BufferView view;
    view.buffer = 0;
    view.byteOffset = buffer.size();
    view.byteLength = bytes;
    view.target = target;
    const auto* begin = static_cast<const unsigned char*>(data);
    buffer.insert(buffer.end(), begin, begin + bytes);
    model_.bufferViews.push_back(view);
    return static_cast<int>(model_.bufferViews.size() - 1);
  }

  tinygltf::Model model_;
};

tinygltf::Value Extras(NodeId id, const std::string& type, const std::string& label = "") {
  tinygltf::Value::Object extras;
  // Ids are below 2^53: a JSON number holds them exactly; the string form is
  // there for readers that parse numbers as 32-bit.
  extras["mcoo_id"] = tinygltf::Value(static_cast<double>(id));
  extras["mcoo_id_str"] = tinygltf::Value(std::to_string(id));
  extras["mcoo_type"] = tinygltf::Value(type);
  if (!label.empty()) extras["label"] = tinygltf::Value(label);
  return tinygltf::Value(std::move(extras));
}

tinygltf::Primitive MakePrimitive(int mode, int positions, int material) {
  tinygltf::Primitive primitive;
  primitive.mode = mode;
  primitive.attributes["POSITION"] = positions;
  primitive.material = material;
  return primitive;
}

}  // namespace

ExportSummary ExportGlb(const SceneGraph& graph, const std::string& path,
                        const ExportOptions& options) {
  GltfBuilder builder;
  ExportSummary summary;
  summary.path = path;
  summary.format = ExportFormat::kGlb;

  if (options.IncludesLayer(Layer::kPoint)) {
    // All map points in one POINTS primitive.
    std::vector<Eigen::Vector3f> positions;
    std::vector<std::array<uint8_t, 4>> colors;
    for (const auto& [id, node] : graph.nodes()) {
      if (!node.Is<PointChunkAttributes>()) continue;
      for (const MapPoint& point : node.As<PointChunkAttributes>().points) {
        positions.push_back(point.position);
        colors.push_back({point.rgb[0], point.rgb[1], point.rgb[2], 255});
      }
    }
    if (!positions.empty()) {
      tinygltf::Primitive primitive =
          MakePrimitive(TINYGLTF_MODE_POINTS, builder.AddVec3(positions, true),
                        builder.AddMaterial("points", {255, 255, 255}, true));
      primitive.attributes["COLOR_0"] = builder.AddColors(colors);
      tinygltf::Node node;
      node.name = "points";
      node.mesh = builder.AddMesh("points", std::move(primitive));
      builder.AddNode(std::move(node));
      summary.points = positions.size();
    }
    // One line strip per session trajectory, keyframes in time order.
    std::map<NodeId, std::vector<std::pair<TimestampNs, Eigen::Vector3f>>> trajectories;
    for (NodeId id : graph.NodesOfType(NodeType::kKeyframe)) {
      const auto& keyframe = graph.GetNode(id).As<KeyframeAttributes>();
      trajectories[keyframe.session].emplace_back(keyframe.timestamp_ns,
                                                  keyframe.map_from_body.translation.cast<float>());
    }
    const int trajectory_material = builder.AddMaterial("trajectory", {255, 40, 40}, true);
    for (auto& [session, poses] : trajectories) {
      std::stable_sort(poses.begin(), poses.end(),
                       [](const auto& a, const auto& b) { return a.first < b.first; });
      std::vector<Eigen::Vector3f> line;
      for (const auto& pose : poses) line.push_back(pose.second);
      tinygltf::Node node;
      node.name = "trajectory " + std::to_string(session);
      node.mesh = builder.AddMesh(
          node.name, MakePrimitive(TINYGLTF_MODE_LINE_STRIP, builder.AddVec3(line, true),
                                   trajectory_material));
      node.extras = Extras(session, "trajectory");
      builder.AddNode(std::move(node));
      summary.poses += line.size();
    }
  }

  if (options.IncludesLayer(Layer::kObject)) {
    // One unit sphere per class colour; each object is a node that scales,
    // rotates and moves it (TRS), with the object id in its extras.
    ObjectAttributes unit;
    unit.semi_axes = Eigen::Vector3d::Ones();
    const TriangleMesh sphere =
        EllipsoidMesh(unit, options.ellipsoid_rings, options.ellipsoid_segments);
    std::vector<uint32_t> indices;
    for (const auto& triangle : sphere.triangles) {
      indices.insert(indices.end(), triangle.begin(), triangle.end());
    }
    int sphere_positions = -1;
    int sphere_indices = -1;
    std::map<std::string, int> class_mesh;
    for (NodeId id : graph.NodesOfType(NodeType::kObject)) {
      const auto& object = graph.GetNode(id).As<ObjectAttributes>();
      if (sphere_positions < 0) {
        sphere_positions = builder.AddVec3(sphere.vertices, true);
        sphere_indices = builder.AddIndices(indices);
      }
      auto mesh = class_mesh.find(object.label);
      if (mesh == class_mesh.end()) {
        tinygltf::Primitive primitive =
            MakePrimitive(TINYGLTF_MODE_TRIANGLES, sphere_positions,
                          builder.AddMaterial(object.label, LabelColor(object.label), false));
        primitive.indices = sphere_indices;
        mesh = class_mesh
                   .emplace(object.label,
                            builder.AddMesh("ellipsoid " + object.label, std::move(primitive)))
                   .first;
      }
      tinygltf::Node node;
      node.name = object.label + " " + std::to_string(id);
      node.mesh = mesh->second;
      node.translation = {object.center.x(), object.center.y(), object.center.z()};
      const Eigen::Quaterniond q = object.rotation.normalized();
      node.rotation = {q.x(), q.y(), q.z(), q.w()};
      node.scale = {object.semi_axes.x(), object.semi_axes.y(), object.semi_axes.z()};
      node.extras = Extras(id, "object", object.label);
      builder.AddNode(std::move(node));
      ++summary.objects;
    }
  }

  if (options.IncludesLayer(Layer::kRoad)) {
    const int road_material = builder.AddMaterial("road", {60, 60, 60}, true);
    for (NodeId id : graph.NodesOfType(NodeType::kRoadSegment)) {
      const auto& road = graph.GetNode(id).As<RoadSegmentAttributes>();
      // LINES: consecutive centre-line points as separate segments.
      std::vector<Eigen::Vector3f> lines;
      for (size_t i = 0; i + 1 < road.centerline.size(); ++i) {
        lines.push_back(road.centerline[i].cast<float>());
        lines.push_back(road.centerline[i + 1].cast<float>());
      }
      tinygltf::Node node;
      node.name = road.name.empty() ? "road " + std::to_string(id) : road.name;
      if (!lines.empty()) {
        node.mesh = builder.AddMesh(
            node.name,
            MakePrimitive(TINYGLTF_MODE_LINE, builder.AddVec3(lines, true), road_material));
      }
      node.extras = Extras(id, "road_segment");
      builder.AddNode(std::move(node));
      ++summary.road_elements;
    }
    for (NodeId id : graph.NodesOfType(NodeType::kIntersection)) {
      const auto& intersection = graph.GetNode(id).As<IntersectionAttributes>();
      tinygltf::Node node;
      node.name =
          intersection.name.empty() ? "intersection " + std::to_string(id) : intersection.name;
      node.translation = {intersection.position.x(), intersection.position.y(),
                          intersection.position.z()};
      node.extras = Extras(id, "intersection");
      builder.AddNode(std::move(node));
      ++summary.road_elements;
    }
  }
  summary.nodes = builder.node_count();
  builder.Write(path);
  return summary;
}

}  // namespace mcoo
