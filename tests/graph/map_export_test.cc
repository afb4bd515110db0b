#include "graph/export/map_export.h"

#include <cstring>
#include <fstream>
#include <map>
#include <set>
#include <sstream>

#include <gtest/gtest.h>
#include <octomap/OcTree.h>
#include <tiny_gltf.h>

#include "graph/scene/example_scene.h"
#include "graph/util/error.h"
#include "graph/util/string_util.h"
#include "test_util.h"

namespace mcoo {
namespace {

size_t CountPoints(const SceneGraph& graph) {
  size_t points = 0;
  for (NodeId id : graph.NodesOfType(NodeType::kPointChunk)) {
    points += graph.GetNode(id).As<PointChunkAttributes>().points.size();
  }
  return points;
}

struct PlyFile {
  std::vector<std::string> header;
  size_t vertices = 0;
  size_t faces = 0;
  std::map<int, std::string> labels;
  std::string body;
};

PlyFile ReadPly(const std::string& path) {
  const std::string content = testing::ReadFile(path);
  PlyFile ply;
  const size_t end = content.find("end_header\n");
  if (end == std::string::npos) return ply;
  std::istringstream header(content.substr(0, end));
  std::string line;
  while (std::getline(header, line)) {
    ply.header.push_back(line);
    const auto fields = SplitWhitespace(line);
    if (fields.size() == 3 && fields[0] == "element" && fields[1] == "vertex") {
      ply.vertices = static_cast<size_t>(*ParseInt(fields[2]));
    }
    if (fields.size() == 3 && fields[0] == "element" && fields[1] == "face") {
      ply.faces = static_cast<size_t>(*ParseInt(fields[2]));
    }
    if (fields.size() >= 4 && fields[0] == "comment" && fields[1] == "label") {
      ply.labels[static_cast<int>(*ParseInt(fields[2]))] =
          line.substr(line.find(fields[2]) + fields[2].size() + 1);
    }
  }
  ply.body = content.substr(end + std::strlen("end_header\n"));
  return ply;
}

class MapExportTest : public ::testing::Test {
 protected:
  MapExportTest() {
    ExampleSceneOptions options;
    options.sessions = 2;
    options.keyframes_per_session = 10;
    graph_ = MakeExampleScene(options);
  }
  std::string Path(const std::string& name) const { return (dir_ / name).string(); }

  testing::TempDir dir_;
  SceneGraph graph_;
};

TEST_F(MapExportTest, PlyHeaderCountsAndVertices) {
  const ExportSummary summary = ExportMap(graph_, ExportFormat::kPly, Path("map.ply"));
  EXPECT_EQ(summary.points, CountPoints(graph_));
  const PlyFile ply = ReadPly(Path("map.ply"));
  ASSERT_GE(ply.header.size(), 3u);
  EXPECT_EQ(ply.header[0], "ply");
  EXPECT_EQ(ply.header[1], "format binary_little_endian 1.0");
  EXPECT_EQ(ply.vertices, CountPoints(graph_));
  EXPECT_EQ(ply.faces, 0u);
  EXPECT_EQ(ply.body.size(), ply.vertices * 27);
  std::set<std::string> labels;
  for (const auto& [index, name] : ply.labels) labels.insert(name);
  EXPECT_TRUE(labels.count("traffic light"));  // names with spaces survive

  // The first vertex is the first point of the first chunk.
  const Node& chunk = graph_.GetNode(graph_.NodesOfType(NodeType::kPointChunk).front());
  const MapPoint& point = chunk.As<PointChunkAttributes>().points.front();
  float xyz[3];
  std::memcpy(xyz, ply.body.data(), sizeof(xyz));
  EXPECT_EQ(xyz[0], point.position.x());
  EXPECT_EQ(xyz[2], point.position.z());
  int32_t label = 0;
  std::memcpy(&label, ply.body.data() + 15, sizeof(label));
  EXPECT_EQ(ply.labels.at(label), chunk.As<PointChunkAttributes>().LabelOf(point));
  double node_id = 0;
  std::memcpy(&node_id, ply.body.data() + 19, sizeof(node_id));
  EXPECT_EQ(static_cast<NodeId>(node_id), point.segment);

  // With ellipsoids: (rings - 1) * segments + 2 vertices and
  // 2 * segments * (rings - 1) triangles per object.
  ExportOptions options;
  options.ply_ellipsoids = true;
  const ExportSummary with = ExportMap(graph_, ExportFormat::kPly, Path("objects.ply"), options);
  const size_t objects = graph_.CountOfType(NodeType::kObject);
  EXPECT_EQ(with.objects, objects);
  const PlyFile meshes = ReadPly(Path("objects.ply"));
  EXPECT_EQ(meshes.vertices, CountPoints(graph_) + objects * (7 * 16 + 2));
  EXPECT_EQ(meshes.faces, objects * 2 * 16 * 7);
  EXPECT_EQ(meshes.body.size(), meshes.vertices * 27 + meshes.faces * 13);

  options.layers = {Layer::kObject};
  ExportMap(graph_, ExportFormat::kPly, Path("only.ply"), options);
  EXPECT_EQ(ReadPly(Path("only.ply")).vertices, objects * (7 * 16 + 2));
}

TEST_F(MapExportTest, GlbLoadsBackThroughTinygltf) {
  const ExportSummary summary = ExportMap(graph_, ExportFormat::kGlb, Path("map.glb"));
  tinygltf::TinyGLTF loader;
  tinygltf::Model model;
  std::string error;
  std::string warning;
  ASSERT_TRUE(loader.LoadBinaryFromFile(&model, &error, &warning, Path("map.glb"))) << error;
  EXPECT_EQ(model.asset.version, "2.0");
  ASSERT_EQ(model.scenes.size(), 1u);
  const tinygltf::Node& root = model.nodes[static_cast<size_t>(model.scenes[0].nodes[0])];
  EXPECT_EQ(root.name, "map");
  EXPECT_EQ(root.children.size() + 1, model.nodes.size());

  std::map<std::string, std::set<NodeId>> ids_by_type;
  size_t point_count = 0;
  size_t line_strips = 0;
  for (const tinygltf::Node& node : model.nodes) {
    if (node.mesh >= 0) {
      for (const tinygltf::Primitive& primitive :
           model.meshes[static_cast<size_t>(node.mesh)].primitives) {
        const tinygltf::Accessor& positions =
            model.accessors[static_cast<size_t>(primitive.attributes.at("POSITION"))];
        if (primitive.mode == TINYGLTF_MODE_POINTS) {
          point_count += positions.count;
          EXPECT_TRUE(primitive.attributes.count("COLOR_0"));
        }
        if (primitive.mode == TINYGLTF_MODE_LINE_STRIP) ++line_strips;
      }
    }
    if (node.extras.IsObject() && node.extras.Has("mcoo_id")) {
      const NodeId id = static_cast<NodeId>(node.extras.Get("mcoo_id").GetNumberAsDouble());
      EXPECT_EQ(std::to_string(id), node.extras.Get("mcoo_id_str").Get<std::string>());
      ids_by_type[node.extras.Get("mcoo_type").Get<std::string>()].insert(id);
    }
  }
  EXPECT_EQ(point_count, CountPoints(graph_));
  EXPECT_EQ(line_strips, 2u);  // one trajectory per session
  const std::vector<NodeId> objects = graph_.NodesOfType(NodeType::kObject);
  EXPECT_EQ(ids_by_type["object"], std::set<NodeId>(objects.begin(), objects.end()));
  EXPECT_EQ(ids_by_type["road_segment"].size(), graph_.CountOfType(NodeType::kRoadSegment));
  EXPECT_EQ(ids_by_type["intersection"].size(), graph_.CountOfType(NodeType::kIntersection));
  EXPECT_EQ(ids_by_type["trajectory"].size(), 2u);
  EXPECT_EQ(summary.objects, objects.size());

  // An object node places the unit sphere: translation = center, scale = semi-axes.
  for (const tinygltf::Node& node : model.nodes) {
    if (!node.extras.IsObject() || !node.extras.Has("mcoo_type") ||
        node.extras.Get("mcoo_type").Get<std::string>() != "object") {
      continue;
    }
    const NodeId id = static_cast<NodeId>(node.extras.Get("mcoo_id").GetNumberAsDouble());
    const auto& object = graph_.GetNode(id).As<ObjectAttributes>();
    ASSERT_EQ(node.translation.size(), 3u);
    EXPECT_DOUBLE_EQ(node.translation[0], object.center.x());
    EXPECT_DOUBLE_EQ(node.scale[2], object.semi_axes.z());
    EXPECT_EQ(node.extras.Get("label").Get<std::string>(), object.label);
  }
}

TEST_F(MapExportTest, OctomapHasOneOccupiedVoxelPerSeparatedPoint) {
  // One keyframe at the origin looking at points on a sphere of radius 4 m,
  // spaced far apart: each point is its own occupied voxel, the rays free
  // the space inside.
  SceneGraph graph;
  KeyframeAttributes keyframe;
  keyframe.map_from_body.translation = Eigen::Vector3d(0.05, 0.05, 0.05);
  graph.AddNode(Node(1, keyframe));
  PointChunkAttributes chunk;
  chunk.keyframe = 1;
  const double resolution = 0.1;
  octomap::OcTree reference(resolution);
  std::set<octomap::OcTreeKey, bool (*)(const octomap::OcTreeKey&, const octomap::OcTreeKey&)> keys(
      [](const octomap::OcTreeKey& a, const octomap::OcTreeKey& b) {
        return std::lexicographical_compare(&a.k[0], &a.k[3], &b.k[0], &b.k[3]);
      });
  for (int i = 0; i < 12; ++i) {
    for (int j = 1; j < 6; ++j) {
      const double azimuth = 2.0 * M_PI * i / 12.0;
      const double polar = M_PI * j / 6.0;
      MapPoint point;
      point.position =
          Eigen::Vector3f(static_cast<float>(4.0 * std::sin(polar) * std::cos(azimuth)),
                          static_cast<float>(4.0 * std::sin(polar) * std::sin(azimuth)),
                          static_cast<float>(4.0 * std::cos(polar)));
      chunk.points.push_back(point);
      keys.insert(reference.coordToKey(point.position.x(), point.position.y(), point.position.z()));
    }
  }
  graph.AddNode(Node(2, chunk));
  ExportOptions options;
  options.octomap_resolution_m = resolution;
  const ExportSummary binary = ExportMap(graph, ExportFormat::kOctomap, Path("map.bt"), options);
  EXPECT_EQ(binary.points, 60u);
  EXPECT_EQ(binary.occupied_voxels, keys.size());
  EXPECT_EQ(keys.size(), 60u);
  EXPECT_GT(binary.free_voxels, 0u);

  octomap::OcTree read(resolution);
  ASSERT_TRUE(read.readBinary(Path("map.bt")));
  size_t occupied = 0;
  for (auto it = read.begin_leafs(); it != read.end_leafs(); ++it) {
    if (read.isNodeOccupied(*it)) {
      ++occupied;
      EXPECT_TRUE(keys.count(it.getKey())) << "unexpected occupied voxel";
    }
  }
  EXPECT_EQ(occupied, keys.size());
  // The space between the keyframe and a point is free.
  const octomap::OcTreeNode* between = read.search(1.0, 0.05, 0.05);
  ASSERT_NE(between, nullptr);
  EXPECT_FALSE(read.isNodeOccupied(between));

  ExportMap(graph, ExportFormat::kOctomap, Path("map.ot"), options);
  std::unique_ptr<octomap::AbstractOcTree> tree(octomap::AbstractOcTree::read(Path("map.ot")));
  auto* full = dynamic_cast<octomap::OcTree*>(tree.get());
  ASSERT_NE(full, nullptr);
  occupied = 0;
  for (auto it = full->begin_leafs(); it != full->end_leafs(); ++it) {
    occupied += full->isNodeOccupied(*it) ? 1 : 0;
  }
  EXPECT_EQ(occupied, keys.size());

  EXPECT_THROW(ExportMap(graph, ExportFormat::kOctomap, Path("map.txt"), options), InputError);
  EXPECT_THROW(ExportMap(SceneGraph(), ExportFormat::kOctomap, Path("empty.bt"), options),
               InputError);
  // The example scene goes through as well (chunks anchored to keyframes).
  EXPECT_GT(ExportMap(graph_, ExportFormat::kOctomap, Path("example.bt")).occupied_voxels, 0u);
}

TEST_F(MapExportTest, TrajectoriesOfOneSession) {
  // Two sessions: the choice is required.
  try {
    ExportMap(graph_, ExportFormat::kTum, Path("traj.tum"));
    FAIL() << "expected an error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("session-1"), std::string::npos) << e.what();
  }
  ExportOptions options;
  options.session = "session-2";
  const ExportSummary tum = ExportMap(graph_, ExportFormat::kTum, Path("traj.tum"), options);
  EXPECT_EQ(tum.poses, 10u);
  const Trajectory read = ReadTrajectory(Path("traj.tum"));
  ASSERT_EQ(read.size(), 10u);
  const Trajectory expected = KeyframeTrajectory(graph_, "session-2");
  for (size_t i = 0; i < read.size(); ++i) {
    EXPECT_EQ(read.poses[i].timestamp_ns, expected.poses[i].timestamp_ns);
    EXPECT_NEAR(
        (read.poses[i].world_from_body.translation - expected.poses[i].world_from_body.translation)
            .norm(),
        0.0, 1e-9);
  }
  options.kitti_times_path = Path("times.txt");
  ExportMap(graph_, ExportFormat::kKitti, Path("traj.kitti"), options);
  TrajectoryReadOptions kitti;
  kitti.format = TrajectoryFormat::kKitti;
  kitti.times_path = Path("times.txt");
  const Trajectory kitti_read = ReadTrajectory(Path("traj.kitti"), kitti);
  ASSERT_EQ(kitti_read.size(), 10u);
  EXPECT_EQ(kitti_read.poses[3].timestamp_ns, expected.poses[3].timestamp_ns);
  EXPECT_NEAR(RotationAngle(kitti_read.poses[3].world_from_body.rotation.inverse() *
                            expected.poses[3].world_from_body.rotation),
              0.0, 1e-6);

  options.session = "no-such-session";
  EXPECT_THROW(ExportMap(graph_, ExportFormat::kTum, Path("x.tum"), options), InputError);
  // Sessions can also be named by id.
  const NodeId session = graph_.NodesOfType(NodeType::kSession).front();
  options.session = std::to_string(session);
  EXPECT_EQ(ExportMap(graph_, ExportFormat::kTum, Path("id.tum"), options).poses, 10u);
}

TEST_F(MapExportTest, NodeLinkJsonShape) {
  ExportOptions options;
  options.source_version = 3;
  ExportMap(graph_, ExportFormat::kJson, Path("graph.json"), options);
  const nlohmann::json json = nlohmann::json::parse(testing::ReadFile(Path("graph.json")));
  EXPECT_EQ(json["graph"]["version"], 3);
  EXPECT_EQ(json["graph"]["embedding_model"]["dimension"], 16);
  ASSERT_EQ(json["nodes"].size(), graph_.num_nodes());
  ASSERT_EQ(json["edges"].size(), graph_.num_edges());
  std::set<std::string> types;
  for (const nlohmann::json& node : json["nodes"]) {
    ASSERT_TRUE(node.contains("id") && node.contains("layer") && node.contains("type") &&
                node.contains("attributes"));
    types.insert(node["type"].get<std::string>());
    const Node& original = graph_.GetNode(node["id"].get<NodeId>());
    EXPECT_EQ(node["type"], NodeTypeName(original.type()));
    EXPECT_EQ(node["layer"], LayerName(original.layer()));
    if (node["type"] == "object") {
      const auto& object = original.As<ObjectAttributes>();
      EXPECT_EQ(node["attributes"]["label"], object.label);
      EXPECT_EQ(node["attributes"]["center"][1].get<double>(), object.center.y());
      EXPECT_EQ(node["attributes"]["semi_axes"].size(), 3u);
      EXPECT_EQ(node["attributes"]["rotation"][3].get<double>(), object.rotation.w());
      EXPECT_FALSE(node.contains("embedding"));
    }
  }
  EXPECT_EQ(types.size(), static_cast<size_t>(kNumNodeTypes));
  for (const nlohmann::json& edge : json["edges"]) {
    ASSERT_TRUE(edge.contains("source") && edge.contains("target") && edge.contains("type"));
    EXPECT_NE(graph_.FindEdge({edge["source"].get<NodeId>(), edge["target"].get<NodeId>(),
                               *ParseEdgeType(edge["type"].get<std::string>())}),
              nullptr);
  }

  options.layers = {Layer::kRoad, Layer::kObject};
  options.json.embedding = true;
  const nlohmann::json filtered = NodeLinkJson(graph_, options);
  EXPECT_EQ(filtered["nodes"].size(),
            graph_.NodesInLayer(Layer::kRoad).size() + graph_.NodesInLayer(Layer::kObject).size());
  for (const nlohmann::json& edge : filtered["edges"]) {
    EXPECT_NE(graph_.GetNode(edge["source"].get<NodeId>()).layer(), Layer::kPoint);
    EXPECT_NE(graph_.GetNode(edge["target"].get<NodeId>()).layer(), Layer::kPoint);
  }
  for (const nlohmann::json& node : filtered["nodes"]) {
    if (node["type"] == "object") {
      EXPECT_EQ(node["embedding"].size(), 16u);
    }
  }
}

TEST(MapExportFormatTest, NamesAndOptions) {
  EXPECT_EQ(ParseExportFormat("GLB", "--format"), ExportFormat::kGlb);
  EXPECT_THROW(ParseExportFormat("obj", "--format"), InputError);
  ExportOptions options;
  options.octomap_resolution_m = 0.0;
  EXPECT_THROW(options.Check(), InputError);
  EXPECT_EQ(LabelColor("car"), LabelColor("car"));
  ObjectAttributes object;
  object.semi_axes = Eigen::Vector3d(2, 1, 0.5);
  const TriangleMesh mesh = EllipsoidMesh(object, 8, 16);
  for (const Eigen::Vector3f& v : mesh.vertices) {
    const double q = std::pow(v.x() / 2.0, 2) + std::pow(v.y() / 1.0, 2) + std::pow(v.z() / 0.5, 2);
    EXPECT_NEAR(q, 1.0, 1e-5);
  }
  // Outward-facing triangles: the normal points away from the centre.
  for (const auto& t : mesh.triangles) {
    const Eigen::Vector3f a = mesh.vertices[t[0]];
    const Eigen::Vector3f normal = (mesh.vertices[t[1]] - a).cross(mesh.vertices[t[2]] - a);
    EXPECT_GT(normal.dot(a + mesh.vertices[t[1]] + mesh.vertices[t[2]]), 0.0f);
  }
}

}  // namespace
}  // namespace mcoo
