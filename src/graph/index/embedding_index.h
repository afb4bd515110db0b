#pragma once

// Cosine k-nearest-neighbour search over node embeddings.
//
// Vectors are L2-normalized on the way in, so cosine similarity ranks like
// Euclidean distance (cos = 1 - d^2 / 2) and the approximate indexes answer
// with L2. Small sets are searched exactly; from `exact_below` vectors on,
// an approximate index answers: an HNSW graph (hnswlib, the default) or a
// FLANN index (hierarchical k-means or randomized kd-trees). Vectors added
// since its last build wait in a small buffer that is searched exactly, so
// every added vector is found at once. Hits are scored with the exact cosine. The index knows its
// embedding model and refuses vectors and queries of another model or dimension.
//
// Searches (const) may run concurrently; Add, Remove, Rebuild, SetChecks
// and Save need exclusive access.

#include <cstddef>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "graph/scene/scene_graph.h"
#include "graph/scene/scene_types.h"

namespace mcoo {

enum class EmbeddingIndexAlgorithm {
  kKMeans,  // FLANN hierarchical k-means tree
  kKdTree,  // FLANN randomized kd-trees
  kHnsw,    // hnswlib hierarchical navigable small-world graph
};

// "kmeans", "kdtree", "hnsw".
std::string EmbeddingIndexAlgorithmName(EmbeddingIndexAlgorithm algorithm);
// The inverse; nullopt for an unknown name.
std::optional<EmbeddingIndexAlgorithm> ParseEmbeddingIndexAlgorithm(const std::string& name);

struct EmbeddingIndexOptions {
  // Below this many vectors searches are exact (brute force); at or above,
  // an approximate index is built. >= 1.
  size_t exact_below = 4096;
  // Which index to build. HNSW answers ~5x faster than the k-means tree
  // (0.14 against 0.70 ms at recall@10 0.987 and 0.999 on 1e5 clustered
  // 512-d vectors) but takes ~3x longer to build (24 against 7 s on two
  // cores) and keeps int8 codes of the vectors beside them (bench/knn_bench).
  EmbeddingIndexAlgorithm algorithm = EmbeddingIndexAlgorithm::kHnsw;
  // k-means tree: children per node (>= 2) and Lloyd iterations per level
  // (>= 1). Two iterations build twice as fast as five at the same recall
  // (bench/knn_bench.cc).
  int kmeans_branching = 32;
  int kmeans_iterations = 2;
  // kd-trees: number of randomized trees (>= 1).
  int kdtree_trees = 8;
  // Candidates FLANN compares exactly per query: the recall/speed trade-off
  // (>= 16). 1024 gives recall@10 >= 0.99 at ~1 ms on 1e5 clustered 512-d
  // vectors (bench/knn_bench.cc).
  int checks = 1024;
  // HNSW: links per node (M, [2, 256]), candidate list while building
  // (efConstruction, >= 1) and while searching (ef, >= 1; a search uses
  // max(ef, k)). hnswlib's defaults M 16, efConstruction 200; ef 32 gives
  // recall@10 0.987 on the clustered benchmark, ef 16 0.95 at 0.09 ms.
  int hnsw_m = 16;
  int hnsw_ef_construction = 200;
  int hnsw_ef = 32;
  // HNSW: the graph keeps int8 codes of the vectors (a quarter of the
  // memory its walk reads) and the ef candidates it finds are re-scored
  // with the float vectors.
  bool hnsw_int8 = true;
  // Vectors added after a build reach FLANN in batches of this size (>= 1);
  // until then they are searched exactly.
  size_t add_batch = 1024;
  // Rebuild from scratch once this fraction of indexed vectors was removed
  // or replaced (0, 1].
  double max_removed_fraction = 0.25;

  // Throws InputError naming the violated constraint.
  void Check() const;
};

// A search result: a node and its cosine similarity to the query.
struct EmbeddingHit {
  NodeId id = kInvalidNodeId;
  float score = 0.0f;
};

class EmbeddingIndex {
 public:
  explicit EmbeddingIndex(const EmbeddingModel& model, const EmbeddingIndexOptions& options = {});
  ~EmbeddingIndex();
  EmbeddingIndex(EmbeddingIndex&&) noexcept;
  EmbeddingIndex& operator=(EmbeddingIndex&&) noexcept;

  // Indexes every node of `graph` that has an embedding (optionally only the
  // types in `types`), built in one batch. Throws InputError when the graph
  // has no embedding model.
  static EmbeddingIndex FromGraph(const SceneGraph& graph,
                                  const EmbeddingIndexOptions& options = {},
                                  const std::vector<NodeType>& types = {});

  const EmbeddingModel& model() const;
  const EmbeddingIndexOptions& options() const;
  size_t size() const;
  bool Contains(NodeId id) const;
  // True when searches go through the approximate index (FLANN or HNSW;
  // size() reached exact_below).
  bool uses_approximate_index() const;

  // Adds a vector, or replaces the vector of `id`. Throws InputError when the
  // dimension is not the model's, or the vector is zero or not finite.
  void Add(NodeId id, std::vector<float> embedding);
  // Adds many at once: `vectors` holds ids.size() rows of model().dimension
  // floats. Faster than Add in a loop (one FLANN update).
  void AddBatch(const std::vector<NodeId>& ids, const std::vector<float>& vectors);
  // False when `id` is not indexed.
  bool Remove(NodeId id);
  // Changes the FLANN search budget (options().checks) without a rebuild.
  void SetChecks(int checks);
  // Changes the HNSW search list (options().hnsw_ef) without a rebuild.
  void SetHnswEf(int ef);
  // Rebuilds the FLANN index over all current vectors (or drops it below
  // exact_below). Add/Remove call it when needed.
  void Rebuild();

  // The k most similar vectors, most similar first. Throws InputError when
  // the query's dimension is not the model's.
  std::vector<EmbeddingHit> Search(std::vector<float> query, size_t k) const;
  // The same, first checking that the query comes from this index's model.
  std::vector<EmbeddingHit> Search(const EmbeddingModel& query_model, std::vector<float> query,
                                   size_t k) const;
  // Exact brute-force search (the reference for recall).
  std::vector<EmbeddingHit> SearchExact(std::vector<float> query, size_t k) const;

  // Throws InputError unless `query_model` is this index's model.
  void CheckQueryModel(const EmbeddingModel& query_model) const;

  // Writes the vectors and ids to `path` and the FLANN tree or HNSW graph to
  // `path`.flann or `path`.hnsw. `source_version`
  // records which map version the index was built from. Compacts first.
  void Save(const std::string& path, uint64_t source_version = 0);
  // Reads an index written by Save; `source_version` (if given) receives the
  // recorded map version. A missing or stale tree or graph (not the one
  // saved with these vectors, checked by hash) is rebuilt from the vectors.
  // Reads files of the previous format (no HNSW fields) too.
  // Throws InputError for a missing or corrupt vector file.
  static EmbeddingIndex Load(const std::string& path, uint64_t* source_version = nullptr);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace mcoo
