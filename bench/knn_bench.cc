// kNN benchmark: cosine search over clustered 512-d embeddings with the map's
// EmbeddingIndex (HNSW graph, FLANN k-means tree and kd-trees, exact brute
// force), beside FAISS in the same run on the same data and queries.
//
//   knn_bench [--sizes 10000,100000] [--dim 512] [--queries 200]
//             [--cluster-size 100] [--spread 1.0] [--threads 1]
//             [--methods flann,hnsw,faiss] [--kmeans-iterations 2]
//             [--kmeans-branching 32]
//
// Data: ClusteredEmbeddings (src/graph/scene/example_scene.h), a two-level
// Gaussian mixture on the unit sphere: sqrt(C) class centres, C = n /
// cluster-size instance centres around them, points around the instances
// with relative noise `spread` (cosine to the instance centre ~0.71 for
// 1.0; 0.6 gives ~0.86 and lets every method reach recall 1). Queries are
// held-out draws from the same mixture. Recall@10 is measured against exact
// brute force; latency is per single query, one thread.

#include <omp.h>

#include <cstdio>
#include <functional>
#include <set>
#include <string>
#include <vector>

#include <faiss/IndexFlat.h>
#include <faiss/IndexHNSW.h>
#include <faiss/IndexIVFFlat.h>

#include "bench/bench_util.h"
#include "graph/index/embedding_index.h"
#include "graph/scene/example_scene.h"

namespace mcoo::bench {
namespace {

constexpr size_t kK = 10;

struct Result {
  std::string method;
  std::string parameters;
  size_t size = 0;
  double build_s = 0.0;
  double p50_ms = 0.0;
  double p95_ms = 0.0;
  double recall = 0.0;
};

using SearchFunction = std::function<std::vector<int64_t>(const float* query)>;

// Times `search` on every query and scores it against `truth`.
Result Measure(const std::string& method, const std::string& parameters, size_t size,
               double build_s, const std::vector<float>& queries, int dim,
               const std::vector<std::vector<int64_t>>& truth, const SearchFunction& search) {
  std::vector<double> times;
  double found = 0.0;
  const size_t count = truth.size();
  for (size_t q = 0; q < count; ++q) {
    const Stopwatch watch;
    const std::vector<int64_t> result = search(queries.data() + q * static_cast<size_t>(dim));
    times.push_back(watch.Milliseconds());
    const std::set<int64_t> exact(truth[q].begin(), truth[q].end());
    for (int64_t id : result) found += exact.count(id);
  }
  Result row;
  row.method = method;
  row.parameters = parameters;
  row.size = size;
  row.build_s = build_s;
  row.p50_ms = Percentile(times, 0.5);
  row.p95_ms = Percentile(times, 0.95);
  row.recall = found / static_cast<double>(count * kK);
  return row;
}

void Print(const Result& row) {
  std::printf("%-16s %-22s %8zu %9.2f %9.3f %9.3f %8.3f\n", row.method.c_str(),
              row.parameters.c_str(), row.size, row.build_s, row.p50_ms, row.p95_ms, row.recall);
  std::fflush(stdout);
}

std::vector<int64_t> Ids(const std::vector<EmbeddingHit>& hits) {
  std::vector<int64_t> ids;
  for (const EmbeddingHit& hit : hits) ids.push_back(static_cast<int64_t>(hit.id) - 1);
  return ids;
}

struct BenchOptions {
  int dim = 512;
  size_t queries = 200;
  size_t cluster_size = 100;
  double spread = 1.0;
  int kmeans_iterations = 2;
  int kmeans_branching = 32;
  std::string methods = "flann,hnsw,faiss";
  bool Runs(const std::string& method) const { return methods.find(method) != std::string::npos; }
};

void RunSize(size_t n, const BenchOptions& bench) {
  const int dim = bench.dim;
  const size_t query_count = bench.queries;
  const size_t cluster_size = bench.cluster_size;
  const double spread = bench.spread;
  const int clusters = static_cast<int>(std::max<size_t>(1, n / cluster_size));
  // One draw, split: the last rows are held-out queries.
  const std::vector<float> all =
      ClusteredEmbeddings(n + query_count, dim, clusters, spread, 20240501 + n);
  const std::vector<float> data(all.begin(), all.begin() + static_cast<std::ptrdiff_t>(n * dim));
  const std::vector<float> queries(all.begin() + static_cast<std::ptrdiff_t>(n * dim), all.end());
  std::vector<NodeId> node_ids(n);
  for (size_t i = 0; i < n; ++i) node_ids[i] = i + 1;
  const EmbeddingModel model{"bench-clip", dim};
  const auto query_vector = [&](const float* q) { return std::vector<float>(q, q + dim); };

  // Exact reference (and its latency).
  EmbeddingIndexOptions exact_options;
  exact_options.exact_below = n + 1;
  EmbeddingIndex exact(model, exact_options);
  Stopwatch watch;
  exact.AddBatch(node_ids, data);
  const double exact_build = watch.Seconds();
  std::vector<std::vector<int64_t>> truth;
  for (size_t q = 0; q < query_count; ++q) {
    truth.push_back(Ids(exact.SearchExact(query_vector(queries.data() + q * dim), kK)));
  }
  Print(Measure("exact", "brute force", n, exact_build, queries, dim, truth,
                [&](const float* q) { return Ids(exact.SearchExact(query_vector(q), kK)); }));

  for (const EmbeddingIndexAlgorithm algorithm :
       {EmbeddingIndexAlgorithm::kKMeans, EmbeddingIndexAlgorithm::kKdTree}) {
    if (!bench.Runs("flann")) break;
    EmbeddingIndexOptions options;
    options.algorithm = algorithm;
    options.kmeans_iterations = bench.kmeans_iterations;
    options.kmeans_branching = bench.kmeans_branching;
    options.exact_below = 1;
    watch = Stopwatch();
    EmbeddingIndex index(model, options);
    index.AddBatch(node_ids, data);
    const double build = watch.Seconds();
    const std::vector<int> checks_list = algorithm == EmbeddingIndexAlgorithm::kKMeans
                                             ? std::vector<int>{256, 512, 1024, 2048, 4096}
                                             : std::vector<int>{1024, 4096, 16384};
    for (int checks : checks_list) {
      index.SetChecks(checks);
      Print(Measure("flann-" + EmbeddingIndexAlgorithmName(algorithm),
                    "checks=" + std::to_string(checks), n, build, queries, dim, truth,
                    [&](const float* q) { return Ids(index.Search(query_vector(q), kK)); }));
    }
  }

  for (const bool int8 : {true, false}) {
    if (!bench.Runs("hnsw")) break;
    // The EmbeddingIndex's HNSW graph (hnswlib with the vectorized L2,
    // built on every core), on int8 codes (default) or float32.
    EmbeddingIndexOptions options;
    options.algorithm = EmbeddingIndexAlgorithm::kHnsw;
    options.hnsw_int8 = int8;
    options.exact_below = 1;
    watch = Stopwatch();
    EmbeddingIndex index(model, options);
    index.AddBatch(node_ids, data);
    const double build = watch.Seconds();
    for (int ef : {16, 24, 32, 64, 128}) {
      index.SetHnswEf(ef);
      Print(Measure(int8 ? "hnsw-int8" : "hnsw-float", "M=16 efC=200 ef=" + std::to_string(ef), n,
                    build, queries, dim, truth,
                    [&](const float* q) { return Ids(index.Search(query_vector(q), kK)); }));
    }
  }

  const auto faiss_search = [&](const faiss::Index& index) {
    return [&index](const float* q) {
      std::vector<float> distances(kK);
      std::vector<faiss::Index::idx_t> labels(kK);
      index.search(1, q, kK, distances.data(), labels.data());
      return std::vector<int64_t>(labels.begin(), labels.end());
    };
  };
  if (!bench.Runs("faiss")) return;
  {
    watch = Stopwatch();
    faiss::IndexFlatIP flat(dim);
    flat.add(static_cast<faiss::Index::idx_t>(n), data.data());
    Print(Measure("faiss-flat", "exact", n, watch.Seconds(), queries, dim, truth,
                  faiss_search(flat)));
  }
  {
    const size_t lists = std::max<size_t>(16, static_cast<size_t>(4 * std::sqrt(n)));
    watch = Stopwatch();
    faiss::IndexFlatIP quantizer(dim);
    faiss::IndexIVFFlat ivf(&quantizer, dim, lists, faiss::METRIC_INNER_PRODUCT);
    ivf.train(static_cast<faiss::Index::idx_t>(n), data.data());
    ivf.add(static_cast<faiss::Index::idx_t>(n), data.data());
    const double build = watch.Seconds();
    for (size_t probes : {4, 16, 32}) {
      ivf.nprobe = probes;
      Print(Measure("faiss-ivf",
                    "nlist=" + std::to_string(lists) + " nprobe=" + std::to_string(probes), n,
                    build, queries, dim, truth, faiss_search(ivf)));
    }
  }
  {
    watch = Stopwatch();
    faiss::IndexHNSWFlat hnsw(dim, 32, faiss::METRIC_INNER_PRODUCT);
    hnsw.add(static_cast<faiss::Index::idx_t>(n), data.data());
    const double build = watch.Seconds();
    for (int ef : {32, 64, 128}) {
      hnsw.hnsw.efSearch = ef;
      Print(Measure("faiss-hnsw", "M=32 ef=" + std::to_string(ef), n, build, queries, dim, truth,
                    faiss_search(hnsw)));
    }
  }
}

}  // namespace
}  // namespace mcoo::bench

int main(int argc, char** argv) {
  using namespace mcoo::bench;
  const std::vector<size_t> sizes = SizeList(Flag(argc, argv, "--sizes", "10000,100000"));
  BenchOptions bench;
  bench.dim = std::atoi(Flag(argc, argv, "--dim", "512").c_str());
  bench.queries = std::strtoull(Flag(argc, argv, "--queries", "200").c_str(), nullptr, 10);
  bench.cluster_size =
      std::strtoull(Flag(argc, argv, "--cluster-size", "100").c_str(), nullptr, 10);
  bench.spread = std::atof(Flag(argc, argv, "--spread", "1.0").c_str());
  bench.kmeans_iterations = std::atoi(Flag(argc, argv, "--kmeans-iterations", "2").c_str());
  bench.kmeans_branching = std::atoi(Flag(argc, argv, "--kmeans-branching", "32").c_str());
  bench.methods = Flag(argc, argv, "--methods", bench.methods);
  omp_set_num_threads(std::atoi(Flag(argc, argv, "--threads", "1").c_str()));
  std::printf(
      "# kNN, cosine, k=10, dim %d, %zu queries, clusters of ~%zu, spread %.2f, "
      "k-means tree: branching %d, %d iterations\n",
      bench.dim, bench.queries, bench.cluster_size, bench.spread, bench.kmeans_branching,
      bench.kmeans_iterations);
  std::printf("%-16s %-22s %8s %9s %9s %9s %8s\n", "method", "parameters", "n", "build_s", "p50_ms",
              "p95_ms", "recall");
  for (size_t n : sizes) RunSize(n, bench);
  return 0;
}
