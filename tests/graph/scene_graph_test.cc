#include "graph/scene/scene_graph.h"

#include <cmath>
#include <set>

#include <gtest/gtest.h>

#include "graph/scene/example_scene.h"
#include "graph/scene/graph_summary.h"
#include "graph/scene/node_json.h"
#include "graph/util/error.h"

namespace mcoo {
namespace {

Node MakeObject(NodeId id, const std::string& label = "car") {
  ObjectAttributes object;
  object.label = label;
  object.center = Eigen::Vector3d(1, 2, 3);
  object.semi_axes = Eigen::Vector3d(1, 0.5, 0.25);
  return Node(id, object);
}

Node MakeKeyframe(NodeId id, double x) {
  KeyframeAttributes keyframe;
  keyframe.map_from_body.translation = Eigen::Vector3d(x, 0, 0);
  keyframe.timestamp_ns = static_cast<TimestampNs>(x * 1e9);
  return Node(id, keyframe);
}

TEST(SceneTypesTest, NamesRoundTripAndLayersAreFixed) {
  for (int i = 0; i < kNumNodeTypes; ++i) {
    const NodeType type = NodeTypeFromIndex(i);
    EXPECT_EQ(ParseNodeType(NodeTypeName(type)), type);
    EXPECT_EQ(NodeTypeFromCode(static_cast<uint8_t>(type)), type);
  }
  for (int i = 0; i < kNumEdgeTypes; ++i) {
    const EdgeType type = EdgeTypeFromIndex(i);
    EXPECT_EQ(ParseEdgeType(EdgeTypeName(type)), type);
  }
  EXPECT_EQ(LayerOf(NodeType::kEnvironment), Layer::kRoot);
  EXPECT_EQ(LayerOf(NodeType::kIntersection), Layer::kRoad);
  EXPECT_EQ(LayerOf(NodeType::kObject), Layer::kObject);
  EXPECT_EQ(LayerOf(NodeType::kPointChunk), Layer::kPoint);
  EXPECT_FALSE(NodeTypeFromCode(99));
  EXPECT_FALSE(ParseLayer("roads"));
}

TEST(IdGeneratorTest, IdsAreUniqueNonZeroAndBelow2To53) {
  IdGenerator ids(7);
  std::set<NodeId> seen;
  for (int i = 0; i < 100000; ++i) {
    const NodeId id = ids.Next();
    ASSERT_NE(id, kInvalidNodeId);
    ASSERT_LE(id, kMaxNodeId);
    ASSERT_TRUE(seen.insert(id).second) << "repeat after " << i;
  }
  IdGenerator first(7);
  IdGenerator second(7);
  for (int i = 0; i < 10; ++i) EXPECT_EQ(first.Next(), second.Next());
  IdGenerator other(8);
  int collisions = 0;
  for (int i = 0; i < 100000; ++i) collisions += seen.count(other.Next()) != 0 ? 1 : 0;
  EXPECT_EQ(collisions, 0);
}

TEST(SceneGraphTest, AddUpdateRemoveNodes) {
  SceneGraph graph;
  graph.AddNode(MakeObject(10));
  graph.AddNode(MakeKeyframe(20, 1.0));
  EXPECT_EQ(graph.num_nodes(), 2u);
  EXPECT_TRUE(graph.HasNode(10));
  EXPECT_EQ(graph.GetNode(10).type(), NodeType::kObject);
  EXPECT_EQ(graph.GetNode(10).layer(), Layer::kObject);
  EXPECT_THROW(graph.AddNode(MakeObject(10)), InputError);
  EXPECT_THROW(graph.AddNode(MakeObject(0)), InputError);
  EXPECT_THROW(graph.AddNode(MakeObject(kMaxNodeId + 1)), InputError);

  Node changed = MakeObject(10, "truck");
  graph.UpdateNode(changed);
  EXPECT_EQ(graph.GetNode(10).As<ObjectAttributes>().label, "truck");
  EXPECT_THROW(graph.UpdateNode(MakeKeyframe(10, 0.0)), InputError);  // type change
  EXPECT_THROW(graph.UpdateNode(MakeObject(11)), InputError);         // absent
  graph.UpsertNode(MakeObject(11));
  EXPECT_EQ(graph.CountOfType(NodeType::kObject), 2u);
  EXPECT_EQ(graph.NodesOfType(NodeType::kObject), (std::vector<NodeId>{10, 11}));
  EXPECT_EQ(graph.NodesInLayer(Layer::kPoint), (std::vector<NodeId>{20}));

  EXPECT_TRUE(graph.RemoveNode(11));
  EXPECT_FALSE(graph.RemoveNode(11));
  EXPECT_EQ(graph.FindNode(11), nullptr);
  EXPECT_THROW(graph.GetNode(11), InputError);
}

TEST(SceneGraphTest, InvalidAttributesAreRefused) {
  SceneGraph graph;
  Node bad = MakeObject(1);
  bad.As<ObjectAttributes>().semi_axes.x() = 0.0;
  EXPECT_THROW(graph.AddNode(bad), InputError);
  bad = MakeObject(1);
  bad.As<ObjectAttributes>().center.y() = std::nan("");
  EXPECT_THROW(graph.AddNode(bad), InputError);
  bad = MakeObject(1);
  bad.As<ObjectAttributes>().rotation = Eigen::Quaterniond(0, 0, 0, 0);
  EXPECT_THROW(graph.AddNode(bad), InputError);
  bad = MakeObject(1);
  bad.metadata = nlohmann::json::array({1, 2});
  EXPECT_THROW(graph.AddNode(bad), InputError);
  PointChunkAttributes chunk;
  MapPoint point;
  point.label = 3;  // no labels in the chunk
  chunk.points.push_back(point);
  EXPECT_THROW(graph.AddNode(Node(2, chunk)), InputError);
  EXPECT_EQ(graph.num_nodes(), 0u);

  Node rotated = MakeObject(3);
  rotated.As<ObjectAttributes>().rotation = Eigen::Quaterniond(2, 0, 0, 0);
  EXPECT_NEAR(graph.AddNode(rotated).As<ObjectAttributes>().rotation.norm(), 1.0, 1e-12);
}

TEST(SceneGraphTest, EdgesFollowTheirTypeRules) {
  SceneGraph graph;
  graph.AddNode(Node(1, EnvironmentAttributes{"env", "map"}));
  graph.AddNode(MakeObject(2));
  graph.AddNode(MakeObject(3));
  graph.AddNode(MakeKeyframe(4, 0));
  graph.AddNode(MakeKeyframe(5, 1));
  RoadSegmentAttributes road;
  road.centerline = {Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitX()};
  graph.AddNode(Node(6, road));

  graph.AddEdge(Edge(4, 5, EdgeType::kOdometry));
  graph.AddEdge(Edge(4, 2, EdgeType::kObservation, 3.0));
  graph.AddEdge(Edge(2, 6, EdgeType::kObjectOnRoad));
  EXPECT_THROW(graph.AddEdge(Edge(2, 5, EdgeType::kOdometry)), InputError);
  EXPECT_THROW(graph.AddEdge(Edge(2, 4, EdgeType::kObservation)), InputError);
  EXPECT_THROW(graph.AddEdge(Edge(6, 2, EdgeType::kObjectOnRoad)), InputError);
  EXPECT_THROW(graph.AddEdge(Edge(4, 4, EdgeType::kCovisibility)), InputError);
  EXPECT_THROW(graph.AddEdge(Edge(4, 99, EdgeType::kCovisibility)), InputError);
  EXPECT_THROW(graph.AddEdge(Edge(2, 1, EdgeType::kHierarchy)), InputError);  // into root
  EXPECT_THROW(graph.AddEdge(Edge(4, 6, EdgeType::kHierarchy)), InputError);  // upwards

  // Undirected relations are normalized: (5, 4) is stored as (4, 5).
  graph.AddEdge(Edge(5, 4, EdgeType::kCovisibility, 12.0));
  ASSERT_NE(graph.FindEdge({4, 5, EdgeType::kCovisibility}), nullptr);
  EXPECT_EQ(graph.FindEdge({5, 4, EdgeType::kCovisibility})->weight, 12.0);
  graph.AddEdge(Edge(3, 2, EdgeType::kObjectNearObject, 2.5));
  EXPECT_EQ(graph.FindEdge({2, 3, EdgeType::kObjectNearObject})->source, 2u);

  // Re-adding replaces.
  graph.AddEdge(Edge(4, 5, EdgeType::kCovisibility, 20.0));
  EXPECT_EQ(graph.CountOfEdgeType(EdgeType::kCovisibility), 1u);
  EXPECT_EQ(graph.FindEdge({4, 5, EdgeType::kCovisibility})->weight, 20.0);

  EXPECT_EQ(graph.EdgesOf(4).size(), 3u);
  EXPECT_EQ(graph.EdgesOf(4, EdgeType::kObservation).size(), 1u);
  EXPECT_TRUE(graph.RemoveEdge({5, 4, EdgeType::kCovisibility}));
  EXPECT_FALSE(graph.RemoveEdge({5, 4, EdgeType::kCovisibility}));

  // Removing a node removes its edges.
  const size_t before = graph.num_edges();
  graph.RemoveNode(2);
  EXPECT_EQ(graph.num_edges(), before - 3);
  EXPECT_TRUE(graph.EdgesOf(2).empty());
  EXPECT_EQ(graph.EdgesOf(4).size(), 1u);
}

TEST(SceneGraphTest, HierarchyHasOneParentAndNoCycles) {
  SceneGraph graph;
  graph.AddNode(Node(1, EnvironmentAttributes{}));
  graph.AddNode(Node(2, SessionAttributes{}));
  graph.AddNode(MakeKeyframe(3, 0));
  graph.AddNode(Node(4, PointChunkAttributes{}));
  graph.AddNode(MakeKeyframe(5, 1));
  graph.AddEdge(Edge(1, 2, EdgeType::kHierarchy));
  graph.AddEdge(Edge(2, 3, EdgeType::kHierarchy));
  graph.AddEdge(Edge(3, 4, EdgeType::kHierarchy));
  graph.AddEdge(Edge(2, 5, EdgeType::kHierarchy));
  EXPECT_EQ(graph.Parent(3), 2u);
  EXPECT_EQ(graph.Parent(1), std::nullopt);
  EXPECT_EQ(graph.Children(2), (std::vector<NodeId>{3, 5}));
  EXPECT_THROW(graph.AddEdge(Edge(1, 3, EdgeType::kHierarchy)), InputError);  // second parent
  EXPECT_THROW(graph.AddEdge(Edge(4, 3, EdgeType::kHierarchy)), InputError);  // chunk as parent
  graph.RemoveNode(5);
  graph.AddNode(MakeKeyframe(5, 1));
  graph.AddEdge(Edge(3, 5, EdgeType::kHierarchy));
  EXPECT_THROW(graph.AddEdge(Edge(5, 3, EdgeType::kHierarchy)), InputError);  // cycle
  EXPECT_EQ(graph.Children(3), (std::vector<NodeId>{4, 5}));
  graph.RemoveEdge({3, 5, EdgeType::kHierarchy});
  EXPECT_EQ(graph.Parent(5), std::nullopt);
}

TEST(SceneGraphTest, EmbeddingsAreNormalizedAndTheModelIsEnforced) {
  SceneGraph graph;
  Node object = MakeObject(1);
  object.embedding = {3.0f, 4.0f, 0.0f};
  EXPECT_THROW(graph.AddNode(object), InputError);  // no model yet
  graph.SetEmbeddingModel({"clip", 3});
  const Node& added = graph.AddNode(object);
  EXPECT_NEAR(added.embedding[0], 0.6f, 1e-6);
  EXPECT_NEAR(added.embedding[1], 0.8f, 1e-6);

  Node wrong = MakeObject(2);
  wrong.embedding = {1.0f, 0.0f};
  EXPECT_THROW(graph.AddNode(wrong), InputError);
  wrong.embedding = {0.0f, 0.0f, 0.0f};
  EXPECT_THROW(graph.AddNode(wrong), InputError);
  wrong.embedding = {1.0f, NAN, 0.0f};
  EXPECT_THROW(graph.AddNode(wrong), InputError);

  EXPECT_NO_THROW(graph.SetEmbeddingModel({"clip", 3}));
  EXPECT_THROW(graph.SetEmbeddingModel({"siglip", 3}), InputError);
  EXPECT_THROW(graph.SetEmbeddingModel({"clip", 4}), InputError);
  EXPECT_THROW(graph.CheckEmbeddingModel({"siglip", 3}, "query"), InputError);
  EXPECT_NO_THROW(graph.CheckEmbeddingModel({"clip", 3}, "query"));
  graph.RemoveNode(1);
  EXPECT_NO_THROW(graph.SetEmbeddingModel({"siglip", 768}));
}

TEST(SceneGraphTest, ExampleSceneHasEveryNodeAndEdgeType) {
  ExampleSceneOptions options;
  options.sessions = 2;
  const SceneGraph graph = MakeExampleScene(options);
  for (int i = 0; i < kNumNodeTypes; ++i) {
    EXPECT_GT(graph.CountOfType(NodeTypeFromIndex(i)), 0u) << NodeTypeName(NodeTypeFromIndex(i));
  }
  for (int i = 0; i < kNumEdgeTypes; ++i) {
    EXPECT_GT(graph.CountOfEdgeType(EdgeTypeFromIndex(i)), 0u)
        << EdgeTypeName(EdgeTypeFromIndex(i));
  }
  // Every node but the environment has a parent.
  for (const auto& [id, node] : graph.nodes()) {
    if (node.type() == NodeType::kEnvironment) continue;
    EXPECT_TRUE(graph.Parent(id).has_value()) << NodeTypeName(node.type()) << " " << id;
  }
  const GraphSummary summary = SummarizeGraph(graph);
  EXPECT_EQ(summary.sessions.size(), 2u);
  EXPECT_EQ(summary.sessions[0].keyframes, 20u);
  EXPECT_EQ(summary.map_points, 2u * 20u * 30u);
  ASSERT_TRUE(summary.bounds);
  EXPECT_LT(summary.bounds->first.x(), 0.0);
  EXPECT_GT(summary.bounds->second.x(), 19.0);
  // Deterministic.
  EXPECT_EQ(MakeExampleScene(options).nodes().begin()->first, graph.nodes().begin()->first);
}

// The core bounds leave out the map's few far points (1% on either side of
// each axis) but never a keyframe or an object.
TEST(GraphSummaryTest, CoreBoundsLeaveOutFarPointsButNoPlacedNode) {
  SceneGraph graph;
  EXPECT_FALSE(SummarizeGraph(graph).core_bounds);
  EXPECT_TRUE(SummarizeGraph(graph).ToJson()["core_bounds"].is_null());
  PointChunkAttributes chunk;
  // 1000 points in [0, 9.99] x [0, 1] x 0, and 5 far ones at +-500 m.
  for (int i = 0; i < 1000; ++i) {
    MapPoint point;
    point.position =
        Eigen::Vector3f(0.01f * static_cast<float>(i), (i % 2 == 0) ? 0.0f : 1.0f, 0.0f);
    chunk.points.push_back(point);
  }
  for (int i = 0; i < 5; ++i) {
    MapPoint point;
    point.position = Eigen::Vector3f(i % 2 == 0 ? 500.0f : -500.0f, 0.0f, 300.0f);
    chunk.points.push_back(point);
  }
  graph.AddNode(Node(1, chunk));
  GraphSummary summary = SummarizeGraph(graph);
  ASSERT_TRUE(summary.bounds && summary.core_bounds);
  EXPECT_EQ(summary.bounds->first.x(), -500.0);
  EXPECT_EQ(summary.bounds->second.z(), 300.0);
  // 1005 points: the 11th smallest and largest of each axis (x: two far
  // points below, three above).
  EXPECT_NEAR(summary.core_bounds->first.x(), 0.08, 1e-6);
  EXPECT_NEAR(summary.core_bounds->second.x(), 9.92, 1e-6);
  EXPECT_EQ(summary.core_bounds->first.y(), 0.0);
  EXPECT_EQ(summary.core_bounds->second.y(), 1.0);
  EXPECT_EQ(summary.core_bounds->second.z(), 0.0);
  // A keyframe and an object outside the points' core stay in.
  graph.AddNode(MakeKeyframe(2, -40.0));
  graph.AddNode(MakeObject(3));  // centre (1, 2, 3)
  summary = SummarizeGraph(graph);
  ASSERT_TRUE(summary.core_bounds);
  EXPECT_EQ(summary.core_bounds->first.x(), -40.0);
  EXPECT_NEAR(summary.core_bounds->second.x(), 9.92, 1e-6);
  EXPECT_EQ(summary.core_bounds->second.y(), 2.0);
  EXPECT_EQ(summary.core_bounds->second.z(), 3.0);
  EXPECT_EQ(summary.bounds->first.x(), -500.0);
  const nlohmann::json json = summary.ToJson();
  EXPECT_EQ(json["core_bounds"]["min"][0], -40.0);
  EXPECT_EQ(json["bounds"]["max"][0], 500.0);
}

// Beyond 2^20 points the percentiles come from an even subsample: here
// every 2nd point, so the 2% of far points at odd indices, which all points
// would put in the core, are not sampled.
TEST(GraphSummaryTest, CoreBoundsOfALargeMapFromASubsample) {
  SceneGraph graph;
  constexpr int kPoints = 1500000;  // stride 2
  PointChunkAttributes chunk;
  chunk.points.resize(kPoints);
  for (int i = 0; i < kPoints; ++i) {
    chunk.points[static_cast<size_t>(i)].position = Eigen::Vector3f(
        i % 50 == 1 ? 5000.0f : 1000.0f * static_cast<float>(i) / kPoints, 0.0f, 0.0f);
  }
  graph.AddNode(Node(1, chunk));
  const GraphSummary summary = SummarizeGraph(graph);
  ASSERT_TRUE(summary.core_bounds);
  EXPECT_NEAR(summary.core_bounds->first.x(), 10.0, 0.01);
  EXPECT_NEAR(summary.core_bounds->second.x(), 990.0, 0.01);
  EXPECT_EQ(summary.map_points, static_cast<size_t>(kPoints));
  EXPECT_EQ(summary.bounds->second.x(), 5000.0);
}

TEST(NodeJsonTest, ObjectsCarryCenterSemiAxesAndRotation) {
  Node object = MakeObject(5);
  object.As<ObjectAttributes>().rotation =
      Eigen::Quaterniond(Eigen::AngleAxisd(0.5, Eigen::Vector3d::UnitZ()));
  object.metadata = {{"note", "x"}};
  const nlohmann::json json = NodeToJson(object);
  EXPECT_EQ(json["id"], 5);
  EXPECT_EQ(json["layer"], "object");
  EXPECT_EQ(json["type"], "object");
  EXPECT_EQ(json["attributes"]["label"], "car");
  EXPECT_EQ(json["attributes"]["center"], nlohmann::json({1.0, 2.0, 3.0}));
  EXPECT_EQ(json["attributes"]["semi_axes"], nlohmann::json({1.0, 0.5, 0.25}));
  ASSERT_EQ(json["attributes"]["rotation"].size(), 4u);
  EXPECT_NEAR(json["attributes"]["rotation"][2].get<double>(), std::sin(0.25), 1e-12);
  EXPECT_NEAR(json["attributes"]["rotation"][3].get<double>(), std::cos(0.25), 1e-12);
  EXPECT_EQ(json["metadata"]["note"], "x");
}

}  // namespace
}  // namespace mcoo
