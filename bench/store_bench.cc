// Map store benchmark: commit a large map (1e6 map points in per-keyframe
// chunks + 1e5 objects with 512-d embeddings), its size on disk, a small
// delta commit, and the time to open it again (store, graph, embedding index
// built or loaded from its saved file).
//
//   store_bench [--objects 100000] [--points 1000000] [--points-per-chunk 1000]
//               [--dim 512] [--dir DIR] [--keep]
//
// Embeddings come from ClusteredEmbeddings (clusters of ~100 objects,
// spread 1.0; see knn_bench.cc), points are spread along a 1 km road.

#include <cstdio>
#include <filesystem>
#include <random>
#include <string>

#include "bench/bench_util.h"
#include "graph/index/embedding_index.h"
#include "graph/scene/example_scene.h"
#include "graph/store/map_store.h"

namespace mcoo::bench {
namespace {

namespace fs = std::filesystem;

SceneGraph BuildMap(size_t objects, size_t points, size_t points_per_chunk, int dim) {
  SceneGraph graph;
  IdGenerator ids(42);
  std::mt19937_64 random(7);
  std::uniform_real_distribution<float> unit(0.0f, 1.0f);
  graph.SetEmbeddingModel({"bench-clip", dim});
  const NodeId environment =
      graph.AddNode(Node(graph.NewNodeId(ids), EnvironmentAttributes{"bench", "map"})).id;
  SessionAttributes session_attributes;
  session_attributes.name = "bench-session";
  const NodeId session = graph.AddNode(Node(graph.NewNodeId(ids), session_attributes)).id;
  graph.AddEdge(Edge(environment, session, EdgeType::kHierarchy));

  const std::vector<float> embeddings = ClusteredEmbeddings(
      objects, dim, static_cast<int>(std::max<size_t>(1, objects / 100)), 1.0, 3);
  const std::vector<std::string>& labels = ExampleLabels();
  for (size_t i = 0; i < objects; ++i) {
    ObjectAttributes object;
    object.center = Eigen::Vector3d(1000.0 * unit(random), 40.0 * unit(random) - 20.0, 1.0);
    object.semi_axes = Eigen::Vector3d(0.5 + unit(random), 0.5, 0.8);
    object.label = labels[i % labels.size()];
    object.label_score = 0.9;
    object.observation_count = 5;
    object.session = session;
    Node node(graph.NewNodeId(ids), object);
    node.embedding.assign(embeddings.begin() + static_cast<std::ptrdiff_t>(i * dim),
                          embeddings.begin() + static_cast<std::ptrdiff_t>((i + 1) * dim));
    graph.AddEdge(Edge(environment, graph.AddNode(std::move(node)).id, EdgeType::kHierarchy));
  }
  const size_t chunks = (points + points_per_chunk - 1) / points_per_chunk;
  NodeId previous = kInvalidNodeId;
  for (size_t c = 0; c < chunks; ++c) {
    KeyframeAttributes keyframe;
    keyframe.map_from_body.translation = Eigen::Vector3d(1000.0 * c / chunks, 0.0, 1.5);
    keyframe.timestamp_ns = static_cast<TimestampNs>(c) * 100'000'000;
    keyframe.session = session;
    const NodeId keyframe_id = graph.AddNode(Node(graph.NewNodeId(ids), keyframe)).id;
    graph.AddEdge(Edge(session, keyframe_id, EdgeType::kHierarchy));
    if (previous != kInvalidNodeId) graph.AddEdge(Edge(previous, keyframe_id, EdgeType::kOdometry));
    previous = keyframe_id;
    PointChunkAttributes chunk;
    chunk.keyframe = keyframe_id;
    const size_t count = std::min(points_per_chunk, points - c * points_per_chunk);
    chunk.points.resize(count);
    for (MapPoint& point : chunk.points) {
      point.position = keyframe.map_from_body.translation.cast<float>() +
                       Eigen::Vector3f(10 * unit(random), 30 * unit(random) - 15, 5 * unit(random));
      point.rgb = {static_cast<uint8_t>(255 * unit(random)), 100, 50};
      point.label = chunk.LabelIndex(labels[static_cast<size_t>(6 * unit(random)) % labels.size()]);
    }
    graph.AddEdge(Edge(keyframe_id, graph.AddNode(Node(graph.NewNodeId(ids), chunk)).id,
                       EdgeType::kHierarchy));
  }
  return graph;
}

double Mib(uint64_t bytes) { return static_cast<double>(bytes) / (1024.0 * 1024.0); }

}  // namespace
}  // namespace mcoo::bench

int main(int argc, char** argv) {
  using namespace mcoo;
  using namespace mcoo::bench;
  const size_t objects =
      std::strtoull(Flag(argc, argv, "--objects", "100000").c_str(), nullptr, 10);
  const size_t points = std::strtoull(Flag(argc, argv, "--points", "1000000").c_str(), nullptr, 10);
  const size_t per_chunk =
      std::strtoull(Flag(argc, argv, "--points-per-chunk", "1000").c_str(), nullptr, 10);
  const int dim = std::atoi(Flag(argc, argv, "--dim", "512").c_str());
  const std::string dir =
      Flag(argc, argv, "--dir", (fs::temp_directory_path() / "mcoo_store_bench").string());
  fs::remove_all(dir);

  Stopwatch watch;
  SceneGraph graph = BuildMap(objects, points, per_chunk, dim);
  std::printf(
      "# %zu objects (%d-d embeddings), %zu map points in %zu chunks: %zu nodes, %zu edges\n",
      objects, dim, points, graph.CountOfType(NodeType::kPointChunk), graph.num_nodes(),
      graph.num_edges());
  std::printf("build graph in memory      %8.2f s\n", watch.Seconds());

  MapVersion version = 0;
  {
    auto store = MapStore::Create(dir);
    watch = Stopwatch();
    version = store->Commit(graph, {"bench", "bench-session"});
    std::printf("commit v%llu (full)          %8.2f s   %8.1f MiB on disk\n",
                static_cast<unsigned long long>(version), watch.Seconds(),
                Mib(store->SizeOnDisk()));
    // A delta: 1000 objects move, 10 chunks are replaced.
    std::vector<NodeId> ids = graph.NodesOfType(NodeType::kObject);
    for (size_t i = 0; i < std::min<size_t>(1000, ids.size()); ++i) {
      Node node = graph.GetNode(ids[i * (ids.size() / 1000)]);
      node.As<ObjectAttributes>().center.z() += 0.1;
      graph.UpdateNode(node);
    }
    const std::vector<NodeId> chunks = graph.NodesOfType(NodeType::kPointChunk);
    for (size_t i = 0; i < std::min<size_t>(10, chunks.size()); ++i) {
      Node node = graph.GetNode(chunks[i]);
      for (MapPoint& point : node.As<PointChunkAttributes>().points) point.position.z() += 0.01f;
      graph.UpdateNode(node);
    }
    watch = Stopwatch();
    version = store->Commit(graph, {"bench", "bench-session"});
    const VersionInfo info = store->GetVersionInfo(version);
    std::printf("commit v%llu (delta: %zu nodes) %6.2f s   %8.1f MiB on disk\n",
                static_cast<unsigned long long>(version), info.nodes_written, watch.Seconds(),
                Mib(store->SizeOnDisk()));
  }
  graph.Clear();

  for (int attempt = 0; attempt < 2; ++attempt) {
    watch = Stopwatch();
    auto store = MapStore::Open(dir);
    const double open_s = watch.Seconds();
    watch = Stopwatch();
    const SceneGraph loaded = store->Load(version);
    const double load_s = watch.Seconds();
    std::printf("open store (%s)          %8.3f s\n", attempt == 0 ? "cold" : "warm", open_s);
    std::printf("load latest graph          %8.3f s   (%zu nodes)\n", load_s, loaded.num_nodes());
    if (attempt == 0) {
      watch = Stopwatch();
      const SceneGraph old = store->Load(1);
      std::printf("load version 1             %8.3f s\n", watch.Seconds());
      watch = Stopwatch();
      EmbeddingIndex index = EmbeddingIndex::FromGraph(loaded);
      std::printf("build embedding index      %8.3f s   (%zu vectors, %s)\n", watch.Seconds(),
                  index.size(), EmbeddingIndexAlgorithmName(index.options().algorithm).c_str());
      const std::string index_path = dir + "/../mcoo_store_bench.idx";
      watch = Stopwatch();
      index.Save(index_path, version);
      std::printf("save embedding index       %8.3f s\n", watch.Seconds());
      watch = Stopwatch();
      const EmbeddingIndex reloaded = EmbeddingIndex::Load(index_path);
      std::printf("load embedding index       %8.3f s\n", watch.Seconds());
      fs::remove(index_path);
      fs::remove(index_path + ".flann");
    }
  }
  if (!HasFlag(argc, argv, "--keep")) fs::remove_all(dir);
  return 0;
}
