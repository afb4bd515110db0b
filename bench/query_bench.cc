// Query benchmark: latency of the query engine and of the HTTP server
// (in-process, loopback, keep-alive clients) on maps of N objects with
// D-dimensional embeddings.
//
//   query_bench [--objects 10000,100000] [--dim 512] [--requests 2000]
//               [--connections 4] [--dir DIR] [--keep] [--write-only]
//
// Endpoints timed: GET /search (text), POST /search (embedding), GET /nodes
// (a page of 100 objects), POST /query (nearest 10); and the same searches
// through QueryEngine directly. `--keep` leaves the map in DIR/map-N so that
// external tools (wrk against `mcoo serve`, bench/http_bench.sh) can use
// it; `--write-only` only writes those maps.

#include <atomic>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <mutex>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "bench/bench_util.h"
#include "graph/scene/example_scene.h"
#include "graph/store/map_store.h"
#include "query/http_server.h"
#include "query/map_service.h"
#include "query/query_engine.h"

// After Eigen (httplib.h pulls in <resolv.h>, whose `_res` macro breaks
// Eigen headers parsed after it).
#include <httplib.h>

namespace mcoo::bench {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

SceneGraph BuildMap(size_t objects, int dim) {
  SceneGraph graph;
  IdGenerator ids(42);
  std::mt19937_64 random(7);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  graph.SetEmbeddingModel({"bench-clip", dim});
  const NodeId environment =
      graph.AddNode(Node(graph.NewNodeId(ids), EnvironmentAttributes{"bench", "map"})).id;
  RoadSegmentAttributes road;
  road.name = "main street";
  road.width_m = 8.0;
  road.centerline = {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1000, 0, 0)};
  const NodeId road_id = graph.AddNode(Node(graph.NewNodeId(ids), road)).id;
  graph.AddEdge(Edge(environment, road_id, EdgeType::kHierarchy));
  const std::vector<float> embeddings = ClusteredEmbeddings(
      objects, dim, static_cast<int>(std::max<size_t>(1, objects / 100)), 1.0, 3);
  const std::vector<std::string>& labels = ExampleLabels();
  for (size_t i = 0; i < objects; ++i) {
    ObjectAttributes object;
    object.center = Eigen::Vector3d(1000.0 * unit(random), 40.0 * unit(random) - 20.0, 1.0);
    object.label = labels[i % labels.size()];
    object.label_score = unit(random);
    Node node(graph.NewNodeId(ids), object);
    node.embedding.assign(embeddings.begin() + static_cast<std::ptrdiff_t>(i * dim),
                          embeddings.begin() + static_cast<std::ptrdiff_t>((i + 1) * dim));
    const NodeId id = graph.AddNode(std::move(node)).id;
    graph.AddEdge(Edge(road_id, id, EdgeType::kHierarchy));
    graph.AddEdge(Edge(id, road_id, EdgeType::kObjectOnRoad));
  }
  return graph;
}

long ResidentKib() {
  std::ifstream status("/proc/self/status");
  std::string key;
  while (status >> key) {
    if (key == "VmRSS:") {
      long kib = 0;
      status >> kib;
      return kib;
    }
    status.ignore(1 << 12, '\n');
  }
  return 0;
}

struct Request {
  std::string name;
  bool post = false;
  std::string path;
  std::string body;
};

void Report(const std::string& name, const std::vector<double>& latencies_ms, double seconds,
            size_t errors) {
  std::printf("  %-28s p50 %7.3f ms  p99 %7.3f ms  max %7.3f ms  %8.0f req/s  errors %zu\n",
              name.c_str(), Percentile(latencies_ms, 0.5), Percentile(latencies_ms, 0.99),
              Percentile(latencies_ms, 1.0),
              static_cast<double>(latencies_ms.size()) / std::max(seconds, 1e-9), errors);
}

void RunHttp(int port, const Request& request, size_t count, int connections) {
  std::vector<double> latencies;
  std::mutex mutex;
  std::atomic<size_t> errors{0};
  std::atomic<size_t> next{0};
  const Stopwatch total;
  std::vector<std::thread> threads;
  for (int c = 0; c < connections; ++c) {
    threads.emplace_back([&]() {
      httplib::Client client("127.0.0.1", port);
      client.set_keep_alive(true);
      client.set_tcp_nodelay(true);
      std::vector<double> own;
      while (next.fetch_add(1) < count) {
        const Stopwatch watch;
        const httplib::Result result =
            request.post ? client.Post(request.path.c_str(), request.body, "application/json")
                         : client.Get(request.path.c_str());
        own.push_back(watch.Milliseconds());
        if (!result || result->status != 200) ++errors;
      }
      std::lock_guard<std::mutex> lock(mutex);
      latencies.insert(latencies.end(), own.begin(), own.end());
    });
  }
  for (std::thread& thread : threads) thread.join();
  Report("http " + request.name, latencies, total.Seconds(), errors);
}

}  // namespace
}  // namespace mcoo::bench

int main(int argc, char** argv) {
  using namespace mcoo;
  using namespace mcoo::bench;
  const std::vector<size_t> sizes = SizeList(Flag(argc, argv, "--objects", "10000,100000"));
  const int dim = std::stoi(Flag(argc, argv, "--dim", "512"));
  const size_t requests = std::stoul(Flag(argc, argv, "--requests", "2000"));
  const int connections = std::stoi(Flag(argc, argv, "--connections", "4"));
  const bool write_only = HasFlag(argc, argv, "--write-only");
  const bool keep = write_only || HasFlag(argc, argv, "--keep");
  const fs::path dir =
      Flag(argc, argv, "--dir", (fs::temp_directory_path() / "mcoo_query_bench").string());
  std::printf(
      "query_bench: dim %d, %zu requests per endpoint, %d connections, %u hardware threads\n", dim,
      requests, connections, std::thread::hardware_concurrency());

  for (const size_t objects : sizes) {
    const fs::path map_dir = dir / ("map-" + std::to_string(objects));
    fs::remove_all(map_dir);
    fs::create_directories(dir);
    const Stopwatch build;
    {
      MapStoreOptions options = MapStore::WriteOptions();
      options.sync = false;
      MapStore::Create(map_dir.string(), options)->Commit(BuildMap(objects, dim), {"bench"});
    }
    std::printf("%zu objects: map built and committed in %.1f s\n", objects, build.Seconds());
    if (write_only) {
      std::printf("  map kept in %s\n", map_dir.string().c_str());
      continue;
    }

    const long rss_before = ResidentKib();
    query::MapServiceOptions service_options;
    auto service = query::MapService::Open(map_dir.string(), service_options);
    const Stopwatch load;
    const auto engine = service->Engine();
    std::printf("  load + tables %.2f s", load.Seconds());
    const Stopwatch index;
    query::SearchRequest warm;
    warm.embedding =
        engine->graph().GetNode(engine->graph().NodesOfType(NodeType::kObject)[0]).embedding;
    engine->Search(warm);
    std::printf(", embedding index %.2f s\n", index.Seconds());

    // Engine only.
    std::mt19937_64 random(11);
    const std::vector<NodeId> object_ids = engine->graph().NodesOfType(NodeType::kObject);
    {
      std::vector<double> text_ms;
      std::vector<double> vector_ms;
      std::vector<double> nearest_ms;
      const Stopwatch total;
      for (size_t i = 0; i < requests; ++i) {
        query::SearchRequest request;
        request.text = ExampleLabels()[i % ExampleLabels().size()];
        Stopwatch watch;
        engine->Search(request);
        text_ms.push_back(watch.Milliseconds());
        request.text.clear();
        request.embedding =
            engine->graph().GetNode(object_ids[random() % object_ids.size()]).embedding;
        watch = Stopwatch();
        engine->Search(request);
        vector_ms.push_back(watch.Milliseconds());
        watch = Stopwatch();
        engine->Nearest(query::Anchor::Point(Eigen::Vector3d(500, 0, 0)), 10, {});
        nearest_ms.push_back(watch.Milliseconds());
      }
      const double seconds = total.Seconds() / 3;
      Report("engine search text", text_ms, seconds, 0);
      Report("engine search embedding", vector_ms, seconds, 0);
      Report("engine nearest", nearest_ms, seconds, 0);
    }

    query::HttpServerOptions options;
    options.port = 0;
    options.access_log = false;
    options.threads = 8;
    query::HttpServer server(std::move(service), options);
    const int port = server.Start();
    const json embedding_body = {
        {"embedding", engine->graph().GetNode(object_ids[object_ids.size() / 2]).embedding},
        {"k", 10}};
    const std::vector<Request> endpoints = {
        {"GET search?q=car&k=10", false, "/api/v1/search?q=car&k=10", ""},
        {"POST search embedding k=10", true, "/api/v1/search", embedding_body.dump()},
        {"GET nodes?type=object&limit=100", false, "/api/v1/nodes?type=object&limit=100", ""},
        {"POST query nearest k=10", true, "/api/v1/query",
         R"({"relation":"nearest","anchor":[500,0,0],"k":10})"},
    };
    for (const Request& request : endpoints) RunHttp(port, request, requests, connections);
    std::printf("  resident memory: %.1f MiB after serving (%.1f MiB before loading)\n",
                ResidentKib() / 1024.0, rss_before / 1024.0);
    server.Stop();
    if (!keep) fs::remove_all(map_dir);
  }
  return 0;
}
