#include "graph/store/map_store.h"

#include <filesystem>
#include <fstream>
#include <functional>
#include <set>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "graph/scene/example_scene.h"
#include "graph/store/record_codec.h"
#include "graph/util/error.h"
#include "test_util.h"

namespace mcoo {
namespace {

namespace fs = std::filesystem;

// Graphs are equal when every node and edge encodes to the same bytes.
void ExpectSameGraph(const SceneGraph& actual, const SceneGraph& expected) {
  ASSERT_EQ(actual.num_nodes(), expected.num_nodes());
  ASSERT_EQ(actual.num_edges(), expected.num_edges());
  EXPECT_EQ(actual.embedding_model(), expected.embedding_model());
  for (const auto& [id, node] : expected.nodes()) {
    const Node* other = actual.FindNode(id);
    ASSERT_NE(other, nullptr) << "node " << id;
    EXPECT_EQ(store::EncodeNodeValue(*other), store::EncodeNodeValue(node))
        << NodeTypeName(node.type()) << " " << id;
  }
  for (const auto& [key, edge] : expected.edges()) {
    const Edge* other = actual.FindEdge(key);
    ASSERT_NE(other, nullptr) << key.ToString();
    EXPECT_EQ(store::EncodeEdgeValue(*other), store::EncodeEdgeValue(edge)) << key.ToString();
  }
}

MapStoreOptions FastWrites() {
  MapStoreOptions options = MapStore::WriteOptions();
  options.sync = false;
  return options;
}

SceneGraph TwoSessionScene() {
  ExampleSceneOptions options;
  options.sessions = 2;
  options.keyframes_per_session = 12;
  return MakeExampleScene(options);
}

std::string ErrorOf(const std::function<void()>& action) {
  try {
    action();
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

bool Contains(const std::string& text, const std::string& needle) {
  return text.find(needle) != std::string::npos;
}

TEST(RecordCodecTest, EveryNodeAndEdgeTypeRoundTrips) {
  const SceneGraph graph = TwoSessionScene();
  std::set<NodeType> node_types;
  for (const auto& [id, node] : graph.nodes()) {
    const std::string value = store::EncodeNodeValue(node);
    const Node decoded = store::DecodeNodeValue(value, id, "test");
    EXPECT_EQ(store::EncodeNodeValue(decoded), value);
    EXPECT_EQ(decoded.metadata, node.metadata);
    EXPECT_EQ(decoded.embedding, node.embedding);
    node_types.insert(node.type());
  }
  EXPECT_EQ(node_types.size(), static_cast<size_t>(kNumNodeTypes));
  std::set<EdgeType> edge_types;
  for (const auto& [key, edge] : graph.edges()) {
    const std::string value = store::EncodeEdgeValue(edge);
    EXPECT_EQ(store::EncodeEdgeValue(store::DecodeEdgeValue(value, key, "test")), value);
    edge_types.insert(key.type);
  }
  EXPECT_EQ(edge_types.size(), static_cast<size_t>(kNumEdgeTypes));
}

TEST(RecordCodecTest, KeysSortByIdThenNewestVersionFirst) {
  EXPECT_LT(store::NodeKey(5, 9), store::NodeKey(5, 2));
  EXPECT_LT(store::NodeKey(5, 2), store::NodeKey(6, 9));
  NodeId id = 0;
  store::Version version = 0;
  ASSERT_TRUE(store::DecodeNodeKey(store::NodeKey(123456789, 42), &id, &version));
  EXPECT_EQ(id, 123456789u);
  EXPECT_EQ(version, 42u);
  EdgeKey edge;
  ASSERT_TRUE(store::DecodeEdgeKey(store::EdgeKey({7, 8, EdgeType::kLoop}, 3), &edge, &version));
  EXPECT_EQ(edge, (EdgeKey{7, 8, EdgeType::kLoop}));
  EXPECT_EQ(version, 3u);
}

TEST(RecordCodecTest, TruncatedOrGarbledValuesAreRefused) {
  const SceneGraph graph = TwoSessionScene();
  const Node& chunk = graph.GetNode(graph.NodesOfType(NodeType::kPointChunk).front());
  const std::string value = store::EncodeNodeValue(chunk);
  EXPECT_THROW(store::DecodeNodeValue(value.substr(0, value.size() / 2), chunk.id, "t"),
               InputError);
  EXPECT_THROW(store::DecodeNodeValue(value + "x", chunk.id, "t"), InputError);
  std::string wrong_type = value;
  wrong_type[2] = static_cast<char>(77);
  EXPECT_THROW(store::DecodeNodeValue(wrong_type, chunk.id, "t"), InputError);
}

TEST(MapStoreTest, CommitAndReopenGivesTheSameGraph) {
  testing::TempDir dir;
  const std::string path = (dir / "map").string();
  const SceneGraph graph = TwoSessionScene();
  {
    auto store = MapStore::Create(path, FastWrites());
    EXPECT_EQ(store->latest_version(), 0u);
    EXPECT_EQ(store->LoadLatest().num_nodes(), 0u);
    EXPECT_EQ(store->Commit(graph, {"synth", "session-1", 0, "first"}), 1u);
  }
  EXPECT_TRUE(MapStore::IsMap(path));
  auto store = MapStore::Open(path);
  EXPECT_TRUE(store->read_only());
  EXPECT_EQ(store->format_version(), kMapFormatVersion);
  ASSERT_EQ(store->latest_version(), 1u);
  ExpectSameGraph(store->Load(1), graph);
  const VersionInfo info = store->GetVersionInfo(1);
  EXPECT_EQ(info.command, "synth");
  EXPECT_EQ(info.session, "session-1");
  EXPECT_EQ(info.message, "first");
  EXPECT_EQ(info.node_count, graph.num_nodes());
  EXPECT_EQ(info.edge_count, graph.num_edges());
  EXPECT_EQ(info.nodes_written, graph.num_nodes());
  EXPECT_EQ(info.edges_written, graph.num_edges());
  ASSERT_TRUE(info.embedding_model);
  EXPECT_EQ(info.embedding_model->name, "example-clip");
  EXPECT_GT(info.time_ns, 0);
  EXPECT_GT(store->SizeOnDisk(), 0u);
  EXPECT_THROW(store->Commit(graph, {"edit"}), InputError);  // read-only
}

TEST(MapStoreTest, EveryVersionStaysReadableAndCommitsWriteOnlyDeltas) {
  testing::TempDir dir;
  const std::string path = (dir / "map").string();
  auto store = MapStore::Create(path, FastWrites());
  SceneGraph v1 = TwoSessionScene();
  store->Commit(v1, {"run", "session-1"});

  // v2: move an object, drop a keyframe (and its edges), add an object.
  SceneGraph v2 = v1;
  const NodeId moved = v2.NodesOfType(NodeType::kObject).front();
  Node object = v2.GetNode(moved);
  object.As<ObjectAttributes>().center.x() += 1.0;
  object.As<ObjectAttributes>().observation_count += 1;
  v2.UpdateNode(object);
  const NodeId dropped = v2.NodesOfType(NodeType::kPointChunk).back();
  const size_t dropped_edges = v2.EdgesOf(dropped).size();
  v2.RemoveNode(dropped);
  IdGenerator ids(99);
  Node added = v2.GetNode(moved);
  added.id = v2.NewNodeId(ids);
  v2.AddNode(added);
  EXPECT_EQ(store->Commit(v2, {"merge", "session-2"}), 2u);

  // v3: the same state again writes nothing but the version record.
  EXPECT_EQ(store->Commit(v2, {"edit"}), 3u);

  // v4: a change set.
  ChangeSet changes;
  Node renamed = v2.GetNode(added.id);
  renamed.As<ObjectAttributes>().label = "van";
  changes.upsert_nodes.push_back(renamed);
  const NodeId removed_object = v2.NodesOfType(NodeType::kObject).back();
  changes.remove_nodes.push_back(removed_object == added.id ? v2.NodesOfType(NodeType::kObject)[1]
                                                            : removed_object);
  const std::vector<NodeId> keyframes = v2.NodesOfType(NodeType::kKeyframe);
  changes.upsert_edges.push_back(Edge(keyframes[0], keyframes[5], EdgeType::kLoop));
  EXPECT_EQ(store->Commit(changes, {"edit", "", 0, "rename"}), 4u);
  SceneGraph v4 = v2;
  ApplyChangeSet(changes, &v4);

  store.reset();
  auto reader = MapStore::Open(path);
  ASSERT_EQ(reader->latest_version(), 4u);
  ExpectSameGraph(reader->Load(1), v1);
  ExpectSameGraph(reader->Load(2), v2);
  ExpectSameGraph(reader->Load(3), v2);
  ExpectSameGraph(reader->Load(4), v4);
  ExpectSameGraph(reader->LoadLatest(), v4);

  const std::vector<VersionInfo> log = reader->Log();
  ASSERT_EQ(log.size(), 4u);
  EXPECT_EQ(log[0].command, "run");
  EXPECT_EQ(log[1].command, "merge");
  EXPECT_EQ(log[1].session, "session-2");
  EXPECT_EQ(log[1].nodes_written, 2u);  // the moved and the added object
  EXPECT_EQ(log[1].nodes_removed, 1u);
  EXPECT_EQ(log[1].edges_written, 0u);
  EXPECT_EQ(log[1].edges_removed, dropped_edges);
  EXPECT_EQ(
      log[2].nodes_written + log[2].nodes_removed + log[2].edges_written + log[2].edges_removed,
      0u);
  EXPECT_EQ(log[3].nodes_written, 1u);
  EXPECT_EQ(log[3].nodes_removed, 1u);
  EXPECT_EQ(log[3].edges_written, 1u);
  EXPECT_EQ(log[3].message, "rename");
  EXPECT_EQ(log[3].node_count, v4.num_nodes());
  for (size_t i = 0; i < log.size(); ++i) EXPECT_EQ(log[i].version, i + 1);
}

TEST(MapStoreTest, LongHistoriesReadBackAtEveryVersion) {
  // One node changes in every version and another comes and goes, so reads
  // must skip long runs of newer and older records of the same id.
  testing::TempDir dir;
  auto store = MapStore::Create((dir / "map").string(), FastWrites());
  constexpr int kVersions = 30;
  for (int v = 1; v <= kVersions; ++v) {
    SceneGraph graph;
    ObjectAttributes counter;
    counter.label = "counter";
    counter.observation_count = v;
    graph.AddNode(Node(5, counter));
    graph.AddNode(Node(9, EnvironmentAttributes{"fixed", "map"}));
    if (v % 2 == 0) graph.AddNode(Node(7, ObjectAttributes{}));
    if (v % 2 == 0) graph.AddEdge(Edge(9, 7, EdgeType::kHierarchy));
    store->Commit(graph, {"edit"});
  }
  // Closing flushes to table files: read those back.
  store.reset();
  store = MapStore::Open((dir / "map").string());
  for (int v = 1; v <= kVersions; ++v) {
    const SceneGraph graph = store->Load(static_cast<MapVersion>(v));
    EXPECT_EQ(graph.GetNode(5).As<ObjectAttributes>().observation_count, v);
    EXPECT_EQ(graph.HasNode(7), v % 2 == 0) << v;
    EXPECT_EQ(graph.num_edges(), v % 2 == 0 ? 1u : 0u) << v;
    EXPECT_EQ(graph.GetNode(9).As<EnvironmentAttributes>().name, "fixed");
  }
  EXPECT_EQ(store->GetVersionInfo(kVersions).nodes_written, 2u);  // counter and node 7
}

TEST(MapStoreTest, InvalidChangeSetsWriteNothing) {
  testing::TempDir dir;
  const std::string path = (dir / "map").string();
  auto store = MapStore::Create(path, FastWrites());
  const SceneGraph graph = TwoSessionScene();
  store->Commit(graph, {"run"});
  ChangeSet bad;
  bad.upsert_edges.push_back(Edge(graph.nodes().begin()->first, 12345, EdgeType::kHierarchy));
  EXPECT_THROW(store->Commit(bad, {"edit"}), InputError);
  ChangeSet missing;
  missing.remove_nodes.push_back(424242);
  EXPECT_THROW(store->Commit(missing, {"edit"}), InputError);
  EXPECT_EQ(store->latest_version(), 1u);
  // The store recovers its cached head and goes on.
  ChangeSet fine;
  fine.remove_nodes.push_back(graph.NodesOfType(NodeType::kSegment).front());
  EXPECT_EQ(store->Commit(fine, {"edit"}), 2u);
  SceneGraph expected = graph;
  ApplyChangeSet(fine, &expected);
  ExpectSameGraph(store->Load(2), expected);
  ExpectSameGraph(store->Load(1), graph);
}

TEST(MapStoreTest, TheEmbeddingModelIsRecordedAndOthersAreRefused) {
  testing::TempDir dir;
  const std::string path = (dir / "map").string();
  auto store = MapStore::Create(path, FastWrites());
  store->Commit(TwoSessionScene(), {"run"});
  ExampleSceneOptions options;
  options.embedding_model = "other-model";
  const std::string error = ErrorOf([&] { store->Commit(MakeExampleScene(options), {"run"}); });
  EXPECT_TRUE(Contains(error, "example-clip (16-d)")) << error;
  EXPECT_TRUE(Contains(error, "other-model (16-d)")) << error;
  ChangeSet changes;
  changes.embedding_model = EmbeddingModel{"example-clip", 32};
  EXPECT_THROW(store->Commit(changes, {"edit"}), InputError);
  // A graph without a model keeps the map's.
  SceneGraph plain;
  plain.AddNode(Node(77, EnvironmentAttributes{"plain", "map"}));
  EXPECT_EQ(store->Commit(plain, {"edit"}), 2u);
  EXPECT_EQ(store->Load(2).embedding_model(), (EmbeddingModel{"example-clip", 16}));
  EXPECT_EQ(store->latest_version(), 2u);
}

TEST(MapStoreTest, BadDirectoriesAreRefusedWithTheirPath) {
  testing::TempDir dir;
  const std::string missing = (dir / "missing").string();
  std::string error = ErrorOf([&] { MapStore::Open(missing); });
  EXPECT_TRUE(Contains(error, missing)) << error;
  EXPECT_TRUE(Contains(error, "no such map directory")) << error;

  const std::string empty = (dir / "empty").string();
  fs::create_directories(empty);
  error = ErrorOf([&] { MapStore::Open(empty); });
  EXPECT_TRUE(Contains(error, empty) && Contains(error, "empty")) << error;

  const std::string random = (dir / "random").string();
  testing::WriteFile(fs::path(random) / "notes.txt", "hello");
  testing::WriteFile(fs::path(random) / "data.bin", std::string(100, '\x07'));
  error = ErrorOf([&] { MapStore::Open(random); });
  EXPECT_TRUE(Contains(error, random) && Contains(error, "not an mcoo map")) << error;

  const std::string file = (dir / "file.txt").string();
  testing::WriteFile(file, "x");
  error = ErrorOf([&] { MapStore::Open(file); });
  EXPECT_TRUE(Contains(error, "not a map directory")) << error;
  EXPECT_THROW(MapStore::Create(random), InputError);  // not empty

  // A real map whose header says a newer format, or is garbage.
  const std::string map = (dir / "map").string();
  MapStore::Create(map, FastWrites())->Commit(TwoSessionScene(), {"run"});
  const fs::path header = fs::path(map) / "MCOO_MAP";
  const std::string original = testing::ReadFile(header);
  nlohmann::json newer = nlohmann::json::parse(original);
  newer["format_version"] = kMapFormatVersion + 1;
  testing::WriteFile(header, newer.dump());
  error = ErrorOf([&] { MapStore::Open(map); });
  EXPECT_TRUE(Contains(error, map) && Contains(error, "newer")) << error;
  testing::WriteFile(header, "{\"format\": \"mcoo-map\", \"format_ver");
  error = ErrorOf([&] { MapStore::Open(map); });
  EXPECT_TRUE(Contains(error, map) && Contains(error, "corrupt map header")) << error;
  testing::WriteFile(header, "{\"format\": \"something-else\", \"format_version\": 1}");
  error = ErrorOf([&] { MapStore::Open(map); });
  EXPECT_TRUE(Contains(error, "not an mcoo map")) << error;
  testing::WriteFile(header, original);
  EXPECT_EQ(MapStore::Open(map)->latest_version(), 1u);

  // A corrupt database: garbage in the manifest pointer.
  const std::string current = testing::ReadFile(fs::path(map) / "CURRENT");
  testing::WriteFile(fs::path(map) / "CURRENT", "MANIFEST-999999\n");
  error = ErrorOf([&] { MapStore::Open(map); });
  EXPECT_TRUE(Contains(error, map) && Contains(error, "corrupt map store")) << error;
  for (const auto& entry : fs::directory_iterator(map)) {
    if (entry.path().filename().string().rfind("MANIFEST-", 0) == 0) {
      testing::WriteFile(entry.path(), std::string(4096, '\x5a'));
    }
  }
  testing::WriteFile(fs::path(map) / "CURRENT", current);
  error = ErrorOf([&] { MapStore::Open(map); });
  EXPECT_TRUE(Contains(error, map) && Contains(error, "corrupt")) << error;
}

TEST(MapStoreTest, OneWriterAtATime) {
  testing::TempDir dir;
  const std::string path = (dir / "map").string();
  auto writer = MapStore::Create(path, FastWrites());
  const std::string error = ErrorOf([&] { MapStore::Open(path, FastWrites()); });
  EXPECT_TRUE(Contains(error, "open for writing")) << error;
  // Readers are fine.
  EXPECT_NO_THROW(MapStore::Open(path));
}

TEST(MapStoreTest, ReadersCatchUpWithTheWriterInProcess) {
  testing::TempDir dir;
  const std::string path = (dir / "map").string();
  auto writer = MapStore::Create(path, FastWrites());
  SceneGraph graph = TwoSessionScene();
  writer->Commit(graph, {"run"});
  auto reader = MapStore::Open(path);
  EXPECT_EQ(reader->latest_version(), 1u);
  for (int i = 0; i < 3; ++i) {
    const NodeId id = graph.NodesOfType(NodeType::kObject)[static_cast<size_t>(i)];
    graph.RemoveNode(id);
    writer->Commit(graph, {"edit"});
  }
  EXPECT_EQ(reader->latest_version(), 1u);
  EXPECT_FALSE(writer->Refresh());
  EXPECT_TRUE(reader->Refresh());
  EXPECT_EQ(reader->latest_version(), 4u);
  ExpectSameGraph(reader->Load(4), graph);
  EXPECT_FALSE(reader->Refresh());
}

TEST(MapStoreTest, OpenOrCreateAndVersionArguments) {
  testing::TempDir dir;
  const std::string path = (dir / "map").string();
  {
    auto store = MapStore::OpenOrCreate(path, FastWrites());
    store->Commit(TwoSessionScene(), {"run"});
  }
  auto store = MapStore::OpenOrCreate(path, FastWrites());
  EXPECT_FALSE(store->read_only());
  EXPECT_EQ(store->latest_version(), 1u);
  EXPECT_THROW(store->Load(0), InputError);
  EXPECT_THROW(store->Load(2), InputError);
  EXPECT_EQ(ParseMapVersion("1", 3, "--version"), 1u);
  EXPECT_EQ(ParseMapVersion(" 3 ", 3, "--version"), 3u);
  EXPECT_TRUE(Contains(ErrorOf([] { ParseMapVersion("0", 3, "--version"); }), "1 to 3"));
  EXPECT_TRUE(Contains(ErrorOf([] { ParseMapVersion("4", 3, "--version"); }), "no version 4"));
  EXPECT_TRUE(Contains(ErrorOf([] { ParseMapVersion("two", 3, "--version"); }), "'two'"));
  EXPECT_TRUE(Contains(ErrorOf([] { ParseMapVersion("1", 0, "--version"); }), "no versions"));
}

}  // namespace
}  // namespace mcoo
