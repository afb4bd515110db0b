#include "graph/index/embedding_index.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <thread>
#include <type_traits>
#include <unordered_map>

#include <hnswlib/hnswlib.h>
#include <flann/flann.hpp>

#include "graph/util/error.h"
#include "graph/util/hash.h"
#include "graph/util/parallel.h"

namespace mcoo {
namespace {

namespace fs = std::filesystem;

// Squared L2 distance of n floats. FLANN's own L2 sums into one float
// accumulator, which the compiler may not reorder without -ffast-math: it
// runs scalar, ~1 us per 512-d pair, and is most of a search's time. Eight
// independent accumulators vectorize; the AVX2 clone (picked at load time
// on CPUs that have it) takes 8 floats per step.
__attribute__((target_clones("avx2", "default"))) float SquaredDistance(const float* a,
                                                                        const float* b, size_t n) {
  float sum[8] = {0, 0, 0, 0, 0, 0, 0, 0};
  size_t i = 0;
  for (; i + 8 <= n; i += 8) {
    for (size_t j = 0; j < 8; ++j) {
      const float d = a[i + j] - b[i + j];
      sum[j] += d * d;
    }
  }
  float tail = 0;
  for (; i < n; ++i) {
    const float d = a[i] - b[i];
    tail += d * d;
  }
  return ((sum[0] + sum[1]) + (sum[2] + sum[3])) + ((sum[4] + sum[5]) + (sum[6] + sum[7])) + tail;
}

// flann::L2 with the vectorized distance (same metric, same saved trees).
struct FastL2 : flann::L2<float> {
  template <typename Iterator1, typename Iterator2>
  ResultType operator()(Iterator1 a, Iterator2 b, size_t size, ResultType worst = -1) const {
    using A = std::remove_cv_t<std::remove_reference_t<decltype(*a)>>;
    using B = std::remove_cv_t<std::remove_reference_t<decltype(*b)>>;
    if constexpr (std::is_same_v<A, float> && std::is_same_v<B, float>) {
      return SquaredDistance(&*a, &*b, size);
    } else {
      // k-means centres in double while the tree is built.
      return flann::L2<float>::operator()(a, b, size, worst);
    }
  }
};

using FlannIndex = flann::Index<FastL2>;

// Squared L2 distance of n int8 values (integer sums vectorize as they are).
__attribute__((target_clones("avx2", "default"))) int32_t SquaredDistanceInt8(const int8_t* a,
                                                                              const int8_t* b,
                                                                              size_t n) {
  int32_t sum = 0;
  for (size_t i = 0; i < n; ++i) {
    const int32_t d = static_cast<int32_t>(a[i]) - static_cast<int32_t>(b[i]);
    sum += d * d;
  }
  return sum;
}

// hnswlib's space for unit vectors under squared L2, with the vectorized
// distances (hnswlib picks its own SIMD at compile time only): float32, or
// int8 (each component times a scale, rounded; a quarter of the memory the
// graph walk reads).
float HnswDistance(const void* a, const void* b, const void* dimension) {
  return SquaredDistance(static_cast<const float*>(a), static_cast<const float*>(b),
                         *static_cast<const size_t*>(dimension));
}

float HnswDistanceInt8(const void* a, const void* b, const void* dimension) {
  return static_cast<float>(SquaredDistanceInt8(static_cast<const int8_t*>(a),
                                                static_cast<const int8_t*>(b),
                                                *static_cast<const size_t*>(dimension)));
}

class HnswSpace : public hnswlib::SpaceInterface<float> {
 public:
  HnswSpace(size_t dimension, bool int8) : dimension_(dimension), int8_(int8) {}
  size_t get_data_size() override { return dimension_ * (int8_ ? 1 : sizeof(float)); }
  hnswlib::DISTFUNC<float> get_dist_func() override {
    return int8_ ? HnswDistanceInt8 : HnswDistance;
  }
  void* get_dist_func_param() override { return &dimension_; }

 private:
  size_t dimension_;
  bool int8_;
};

using HnswIndex = hnswlib::HierarchicalNSW<float>;

// Version 1 files predate the HNSW fields.
constexpr char kMagic[8] = {'M', 'C', 'O', 'O', 'E', 'I', 'X', '2'};
constexpr char kMagicV1[8] = {'M', 'C', 'O', 'O', 'E', 'I', 'X', '1'};

float Dot(const float* a, const float* b, size_t n) {
  // Four accumulators let the compiler vectorize without -ffast-math.
  float s0 = 0, s1 = 0, s2 = 0, s3 = 0;
  size_t i = 0;
  for (; i + 4 <= n; i += 4) {
    s0 += a[i] * b[i];
    s1 += a[i + 1] * b[i + 1];
    s2 += a[i + 2] * b[i + 2];
    s3 += a[i + 3] * b[i + 3];
  }
  for (; i < n; ++i) s0 += a[i] * b[i];
  return (s0 + s1) + (s2 + s3);
}

bool Better(const EmbeddingHit& a, const EmbeddingHit& b) {
  if (a.score != b.score) return a.score > b.score;
  return a.id < b.id;
}

// Keeps the k best hits seen so far.
class TopK {
 public:
  explicit TopK(size_t k) : k_(k) {}
  void Offer(NodeId id, float score) {
    if (k_ == 0) return;
    const EmbeddingHit hit{id, score};
    if (heap_.size() < k_) {
      heap_.push_back(hit);
      std::push_heap(heap_.begin(), heap_.end(), Better);
    } else if (Better(hit, heap_.front())) {
      std::pop_heap(heap_.begin(), heap_.end(), Better);
      heap_.back() = hit;
      std::push_heap(heap_.begin(), heap_.end(), Better);
    }
  }
  std::vector<EmbeddingHit> Take() {
    std::sort(heap_.begin(), heap_.end(), Better);
    return std::move(heap_);
  }

 private:
  size_t k_;
  // A heap whose front is the worst kept hit.
  std::vector<EmbeddingHit> heap_;
};

template <typename T>
void WritePod(std::ofstream& out, const T& value) {
  out.write(reinterpret_cast<const char*>(&value), sizeof(T));
}

template <typename T>
T ReadPod(std::ifstream& in, const std::string& path) {
  T value{};
  in.read(reinterpret_cast<char*>(&value), sizeof(T));
  if (!in) ThrowInputError(path, "corrupt embedding index (truncated)");
  return value;
}

// A 64-bit hash of a file (HashBytes over it, then its length); nullopt
// when unreadable.
std::optional<uint64_t> HashFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return std::nullopt;
  uint64_t hash = kHashSeed;
  // A multiple of 8 bytes per read: the same value as one HashBytes call.
  std::vector<char> buffer(1 << 20);
  uint64_t total = 0;
  while (in) {
    in.read(buffer.data(), static_cast<std::streamsize>(buffer.size()));
    const size_t got = static_cast<size_t>(in.gcount());
    hash = HashBytes(hash, buffer.data(), got);
    total += got;
  }
  return hash ^ total;
}

}  // namespace

std::string EmbeddingIndexAlgorithmName(EmbeddingIndexAlgorithm algorithm) {
  switch (algorithm) {
    case EmbeddingIndexAlgorithm::kKMeans:
      return "kmeans";
    case EmbeddingIndexAlgorithm::kKdTree:
      return "kdtree";
    case EmbeddingIndexAlgorithm::kHnsw:
      return "hnsw";
  }
  return "unknown";
}

std::optional<EmbeddingIndexAlgorithm> ParseEmbeddingIndexAlgorithm(const std::string& name) {
  for (const EmbeddingIndexAlgorithm algorithm :
       {EmbeddingIndexAlgorithm::kKMeans, EmbeddingIndexAlgorithm::kKdTree,
        EmbeddingIndexAlgorithm::kHnsw}) {
    if (name == EmbeddingIndexAlgorithmName(algorithm)) return algorithm;
  }
  return std::nullopt;
}

void EmbeddingIndexOptions::Check() const {
  const std::string what = "EmbeddingIndexOptions";
  if (exact_below < 1) ThrowInputError(what + ".exact_below", "must be >= 1");
  if (kmeans_branching < 2) ThrowInputError(what + ".kmeans_branching", "must be >= 2");
  if (kmeans_iterations < 1) ThrowInputError(what + ".kmeans_iterations", "must be >= 1");
  if (kdtree_trees < 1) ThrowInputError(what + ".kdtree_trees", "must be >= 1");
  if (checks < 16) ThrowInputError(what + ".checks", "must be >= 16");
  if (hnsw_m < 2 || hnsw_m > 256) ThrowInputError(what + ".hnsw_m", "must be in [2, 256]");
  if (hnsw_ef_construction < 1) ThrowInputError(what + ".hnsw_ef_construction", "must be >= 1");
  if (hnsw_ef < 1) ThrowInputError(what + ".hnsw_ef", "must be >= 1");
  if (add_batch < 1) ThrowInputError(what + ".add_batch", "must be >= 1");
  if (!(max_removed_fraction > 0.0 && max_removed_fraction <= 1.0)) {
    ThrowInputError(what + ".max_removed_fraction", "must be in (0, 1]");
  }
}

struct EmbeddingIndex::Impl {
  EmbeddingModel model;
  EmbeddingIndexOptions options;
  size_t dimension = 0;

  // Vector storage. FLANN keeps pointers into these blocks (it copies
  // nothing), so a block never moves or shrinks while the index lives.
  std::vector<std::unique_ptr<float[]>> blocks;
  // The block being filled and how many rows it has room for.
  float* open_block = nullptr;
  size_t open_capacity = 0;
  size_t open_used = 0;

  // Per row (= FLANN point id, in insertion order): data and node (0 once removed).
  std::vector<const float*> row_data;
  std::vector<NodeId> row_id;
  std::unordered_map<NodeId, size_t> row_of;
  size_t live = 0;

  // The approximate index: a FLANN index or an HNSW graph (labels = rows).
  std::unique_ptr<FlannIndex> flann;
  std::unique_ptr<HnswSpace> hnsw_space;
  std::unique_ptr<HnswIndex> hnsw;
  // int8 storage (options.hnsw_int8): component * hnsw_scale, rounded and
  // clamped to [-127, 127]; the scale maps the largest component of the
  // vectors the graph was built from to 127.
  float hnsw_scale = 0.0f;

  // A row as the graph stores it: the floats, or their int8 codes in `codes`.
  const void* HnswRow(const float* row, std::vector<int8_t>* codes) const {
    if (!options.hnsw_int8) return row;
    codes->resize(dimension);
    for (size_t i = 0; i < dimension; ++i) {
      const float code = std::round(row[i] * hnsw_scale);
      (*codes)[i] = static_cast<int8_t>(std::clamp(code, -127.0f, 127.0f));
    }
    return codes->data();
  }
  // Rows [0, ann_rows) are in the index; later rows wait in the open block.
  size_t ann_rows = 0;
  size_t ann_removed = 0;

  bool has_ann() const { return flann != nullptr || hnsw != nullptr; }

  // Rows [first, first + count) (contiguous at `data`) into the index.
  void AddToAnn(const float* data, size_t first, size_t count) {
    if (flann) {
      flann->addPoints(flann::Matrix<float>(const_cast<float*>(data), count, dimension));
    } else if (hnsw) {
      if (hnsw->max_elements_ < first + count) {
        hnsw->resizeIndex(std::max(first + count, hnsw->max_elements_ * 3 / 2));
      }
      // hnswlib's insertions lock per node, so they may run concurrently.
      ParallelFor(count, std::max(1u, std::thread::hardware_concurrency()), [&](size_t i) {
        std::vector<int8_t> codes;
        hnsw->addPoint(HnswRow(data + i * dimension, &codes), first + i);
      });
    }
    ann_rows = first + count;
  }

  void RemoveFromAnn(size_t row) {
    if (flann) flann->removePoint(row);
    if (hnsw) hnsw->markDelete(row);
    ++ann_removed;
  }
  // True when storage is one block of live rows, all in the index (or none).
  bool compact = true;

  flann::IndexParams FlannParams() const {
    if (options.algorithm == EmbeddingIndexAlgorithm::kKdTree) {
      return flann::KDTreeIndexParams(options.kdtree_trees);
    }
    return flann::KMeansIndexParams(options.kmeans_branching, options.kmeans_iterations);
  }

  std::vector<float> Normalized(std::vector<float> vector, const std::string& what) const {
    NormalizeEmbedding(&vector, model, what);
    return vector;
  }

  float* NewBlock(size_t rows) {
    blocks.push_back(std::make_unique<float[]>(rows * dimension));
    return blocks.back().get();
  }

  // Sends the open block's rows to the index and closes the block.
  void FlushOpenBlock() {
    if (open_block != nullptr && open_used > 0 && has_ann()) {
      const size_t first = row_data.size() - open_used;
      if (first == ann_rows) AddToAnn(open_block, first, open_used);
    }
    open_block = nullptr;
    open_capacity = 0;
    open_used = 0;
  }

  void AppendRow(NodeId id, const float* data) {
    if (open_block == nullptr || open_used == open_capacity) {
      FlushOpenBlock();
      open_capacity = options.add_batch;
      open_block = NewBlock(open_capacity);
    }
    float* row = open_block + open_used * dimension;
    std::memcpy(row, data, dimension * sizeof(float));
    ++open_used;
    row_data.push_back(row);
    row_id.push_back(id);
    row_of[id] = row_data.size() - 1;
    ++live;
    compact = false;
    if (open_used == open_capacity) FlushOpenBlock();
  }

  void RemoveRow(size_t row) {
    row_of.erase(row_id[row]);
    row_id[row] = kInvalidNodeId;
    --live;
    compact = false;
    if (row < ann_rows) RemoveFromAnn(row);
  }

  void MaybeRebuild() {
    const bool grown_enough = !has_ann() && live >= options.exact_below;
    const bool too_many_removed =
        has_ann() && static_cast<double>(ann_removed) >
                         options.max_removed_fraction * static_cast<double>(ann_rows);
    if (grown_enough || too_many_removed) Rebuild();
  }

  // Compacts storage into one block and rebuilds FLANN over it.
  void Rebuild() {
    std::unique_ptr<float[]> block =
        std::make_unique<float[]>(std::max<size_t>(live, 1) * dimension);
    std::vector<const float*> new_data;
    std::vector<NodeId> new_ids;
    new_data.reserve(live);
    new_ids.reserve(live);
    for (size_t row = 0; row < row_id.size(); ++row) {
      if (row_id[row] == kInvalidNodeId) continue;
      float* destination = block.get() + new_ids.size() * dimension;
      std::memcpy(destination, row_data[row], dimension * sizeof(float));
      new_data.push_back(destination);
      new_ids.push_back(row_id[row]);
    }
    flann.reset();
    hnsw.reset();
    blocks.clear();
    blocks.push_back(std::move(block));
    open_block = nullptr;
    open_capacity = 0;
    open_used = 0;
    row_data = std::move(new_data);
    row_id = std::move(new_ids);
    row_of.clear();
    for (size_t row = 0; row < row_id.size(); ++row) row_of[row_id[row]] = row;
    ann_rows = 0;
    ann_removed = 0;
    compact = true;
    if (live < options.exact_below) return;
    if (options.algorithm == EmbeddingIndexAlgorithm::kHnsw) {
      NewHnsw(live);
      AddToAnn(blocks.front().get(), 0, live);
    } else {
      flann = std::make_unique<FlannIndex>(
          flann::Matrix<float>(blocks.front().get(), live, dimension), FlannParams());
      flann->buildIndex();
      ann_rows = live;
    }
  }

  void NewHnsw(size_t capacity) {
    float largest = 0.0f;
    for (size_t row = 0; row < row_data.size(); ++row) {
      if (row_id[row] == kInvalidNodeId) continue;
      for (size_t i = 0; i < dimension; ++i)
        largest = std::max(largest, std::abs(row_data[row][i]));
    }
    hnsw_scale = 127.0f / std::max(largest, 1e-6f);
    hnsw_space = std::make_unique<HnswSpace>(dimension, options.hnsw_int8);
    // A fixed seed: the same vectors give the same graph (up to the order
    // of concurrent insertions).
    hnsw = std::make_unique<HnswIndex>(hnsw_space.get(), std::max<size_t>(capacity, 1),
                                       static_cast<size_t>(options.hnsw_m),
                                       static_cast<size_t>(options.hnsw_ef_construction), 100);
    hnsw->setEf(static_cast<size_t>(options.hnsw_ef));
  }

  void Exact(const float* query, size_t first_row, TopK* top) const {
    for (size_t row = first_row; row < row_id.size(); ++row) {
      if (row_id[row] == kInvalidNodeId) continue;
      top->Offer(row_id[row], Dot(query, row_data[row], dimension));
    }
  }

  std::vector<EmbeddingHit> Search(const std::vector<float>& query, size_t k) const {
    TopK top(k);
    if (k == 0 || live == 0) return top.Take();
    if (!has_ann()) {
      Exact(query.data(), 0, &top);
      return top.Take();
    }
    const size_t indexed = ann_rows - ann_removed;
    const size_t knn = std::min(k, indexed);
    if (knn > 0 && hnsw) {
      // ef = max(hnsw_ef, k): a larger k widens the search by itself. The
      // whole candidate list is re-scored with the float vectors (the int8
      // distances only choose it).
      std::vector<int8_t> codes;
      const size_t wanted =
          options.hnsw_int8 ? std::min(std::max(knn, static_cast<size_t>(options.hnsw_ef)), indexed)
                            : knn;
      auto found = hnsw->searchKnn(HnswRow(query.data(), &codes), wanted);
      for (; !found.empty(); found.pop()) {
        const size_t row = found.top().second;
        if (row >= row_id.size() || row_id[row] == kInvalidNodeId) continue;
        top.Offer(row_id[row], Dot(query.data(), row_data[row], dimension));
      }
    } else if (knn > 0) {
      std::vector<size_t> indices(knn);
      std::vector<float> distances(knn);
      flann::Matrix<size_t> index_matrix(indices.data(), 1, knn);
      flann::Matrix<float> distance_matrix(distances.data(), 1, knn);
      flann::SearchParams params(options.checks);
      flann->knnSearch(flann::Matrix<float>(const_cast<float*>(query.data()), 1, dimension),
                       index_matrix, distance_matrix, knn, params);
      for (size_t i = 0; i < knn; ++i) {
        const size_t row = indices[i];
        if (row >= row_id.size() || row_id[row] == kInvalidNodeId) continue;
        // The exact cosine, not the approximate distance FLANN reports.
        top.Offer(row_id[row], Dot(query.data(), row_data[row], dimension));
      }
    }
    Exact(query.data(), ann_rows, &top);
    return top.Take();
  }
};

EmbeddingIndex::EmbeddingIndex(const EmbeddingModel& model, const EmbeddingIndexOptions& options)
    : impl_(std::make_unique<Impl>()) {
  model.Check();
  options.Check();
  flann::log_verbosity(flann::FLANN_LOG_NONE);
  impl_->model = model;
  impl_->options = options;
  impl_->dimension = static_cast<size_t>(model.dimension);
}

EmbeddingIndex::~EmbeddingIndex() = default;
EmbeddingIndex::EmbeddingIndex(EmbeddingIndex&&) noexcept = default;
EmbeddingIndex& EmbeddingIndex::operator=(EmbeddingIndex&&) noexcept = default;

EmbeddingIndex EmbeddingIndex::FromGraph(const SceneGraph& graph,
                                         const EmbeddingIndexOptions& options,
                                         const std::vector<NodeType>& types) {
  if (!graph.embedding_model()) {
    ThrowInputError("embedding index", "the map has no embedding model");
  }
  EmbeddingIndex index(*graph.embedding_model(), options);
  std::vector<NodeId> ids;
  std::vector<float> vectors;
  for (const auto& [id, node] : graph.nodes()) {
    if (node.embedding.empty()) continue;
    if (!types.empty() && std::find(types.begin(), types.end(), node.type()) == types.end()) {
      continue;
    }
    ids.push_back(id);
    vectors.insert(vectors.end(), node.embedding.begin(), node.embedding.end());
  }
  index.AddBatch(ids, vectors);
  return index;
}

const EmbeddingModel& EmbeddingIndex::model() const { return impl_->model; }
const EmbeddingIndexOptions& EmbeddingIndex::options() const { return impl_->options; }
size_t EmbeddingIndex::size() const { return impl_->live; }
bool EmbeddingIndex::Contains(NodeId id) const { return impl_->row_of.count(id) != 0; }
bool EmbeddingIndex::uses_approximate_index() const { return impl_->has_ann(); }

void EmbeddingIndex::Add(NodeId id, std::vector<float> embedding) {
  const std::vector<float> vector =
      impl_->Normalized(std::move(embedding), "embedding of node " + std::to_string(id));
  const auto existing = impl_->row_of.find(id);
  if (existing != impl_->row_of.end()) impl_->RemoveRow(existing->second);
  impl_->AppendRow(id, vector.data());
  impl_->MaybeRebuild();
}

void EmbeddingIndex::AddBatch(const std::vector<NodeId>& ids, const std::vector<float>& vectors) {
  Impl& impl = *impl_;
  if (vectors.size() != ids.size() * impl.dimension) {
    ThrowInputError("embedding batch", std::to_string(vectors.size()) + " floats for " +
                                           std::to_string(ids.size()) + " vectors of model " +
                                           impl.model.ToString());
  }
  if (ids.empty()) return;
  // Normalize everything first, so a bad vector leaves the index unchanged.
  std::unique_ptr<float[]> block = std::make_unique<float[]>(vectors.size());
  for (size_t i = 0; i < ids.size(); ++i) {
    std::vector<float> row(vectors.begin() + static_cast<std::ptrdiff_t>(i * impl.dimension),
                           vectors.begin() + static_cast<std::ptrdiff_t>((i + 1) * impl.dimension));
    row = impl.Normalized(std::move(row), "embedding of node " + std::to_string(ids[i]));
    std::memcpy(block.get() + i * impl.dimension, row.data(), impl.dimension * sizeof(float));
  }
  for (NodeId id : ids) {
    const auto existing = impl.row_of.find(id);
    if (existing != impl.row_of.end()) impl.RemoveRow(existing->second);
  }
  impl.FlushOpenBlock();
  float* data = block.get();
  impl.blocks.push_back(std::move(block));
  const size_t first = impl.row_data.size();
  for (size_t i = 0; i < ids.size(); ++i) {
    const auto existing = impl.row_of.find(ids[i]);
    // A repeated id within the batch: the last vector wins.
    if (existing != impl.row_of.end()) impl.RemoveRow(existing->second);
    impl.row_data.push_back(data + i * impl.dimension);
    impl.row_id.push_back(ids[i]);
    impl.row_of[ids[i]] = impl.row_data.size() - 1;
    ++impl.live;
  }
  impl.compact = false;
  if (impl.has_ann() && first == impl.ann_rows) {
    impl.AddToAnn(data, first, ids.size());
    // Rows replaced by a later row of the same batch went in too: drop them.
    for (size_t row = first; row < impl.ann_rows; ++row) {
      if (impl.row_id[row] == kInvalidNodeId) impl.RemoveFromAnn(row);
    }
  }
  impl.MaybeRebuild();
  // A first batch fills the one block: nothing to compact.
  if (first == 0 && impl.blocks.size() == 1 && impl.live == impl.row_data.size()) {
    impl.compact = true;
  }
}

bool EmbeddingIndex::Remove(NodeId id) {
  const auto existing = impl_->row_of.find(id);
  if (existing == impl_->row_of.end()) return false;
  impl_->RemoveRow(existing->second);
  impl_->MaybeRebuild();
  return true;
}

void EmbeddingIndex::SetChecks(int checks) {
  EmbeddingIndexOptions options = impl_->options;
  options.checks = checks;
  options.Check();
  impl_->options = options;
}

void EmbeddingIndex::SetHnswEf(int ef) {
  EmbeddingIndexOptions options = impl_->options;
  options.hnsw_ef = ef;
  options.Check();
  impl_->options = options;
  if (impl_->hnsw) impl_->hnsw->setEf(static_cast<size_t>(ef));
}

void EmbeddingIndex::Rebuild() { impl_->Rebuild(); }

std::vector<EmbeddingHit> EmbeddingIndex::Search(std::vector<float> query, size_t k) const {
  const std::vector<float> normalized = impl_->Normalized(std::move(query), "query");
  return impl_->Search(normalized, k);
}

std::vector<EmbeddingHit> EmbeddingIndex::Search(const EmbeddingModel& query_model,
                                                 std::vector<float> query, size_t k) const {
  CheckQueryModel(query_model);
  return Search(std::move(query), k);
}

std::vector<EmbeddingHit> EmbeddingIndex::SearchExact(std::vector<float> query, size_t k) const {
  const std::vector<float> normalized = impl_->Normalized(std::move(query), "query");
  TopK top(k);
  impl_->Exact(normalized.data(), 0, &top);
  return top.Take();
}

void EmbeddingIndex::CheckQueryModel(const EmbeddingModel& query_model) const {
  if (query_model != impl_->model) {
    ThrowInputError("query", "embedding model " + query_model.ToString() +
                                 " does not match the map's " + impl_->model.ToString());
  }
}

void EmbeddingIndex::Save(const std::string& path, uint64_t source_version) {
  Impl& impl = *impl_;
  if (!impl.compact) impl.Rebuild();
  // The index (FLANN tree or HNSW graph) first: the vector file records its
  // hash, so that Load only hands the library a file it wrote itself for
  // exactly these vectors (neither library can reject a foreign or damaged
  // file safely).
  const std::string ann_path = path + (impl.hnsw ? ".hnsw" : ".flann");
  uint64_t ann_hash = 0;
  std::error_code error;
  if (impl.has_ann()) {
    try {
      if (impl.flann) impl.flann->save(ann_path + ".tmp");
      if (impl.hnsw) impl.hnsw->saveIndex(ann_path + ".tmp");
    } catch (const std::exception& e) {
      ThrowInputError(ann_path, std::string("cannot write the index: ") + e.what());
    }
    const std::optional<uint64_t> hash = HashFile(ann_path + ".tmp");
    if (!hash) ThrowInputError(ann_path, "cannot write the index");
    ann_hash = *hash;
  }
  const std::string temporary = path + ".tmp";
  {
    std::ofstream out(temporary, std::ios::binary | std::ios::trunc);
    if (!out) ThrowInputError(path, "cannot write the embedding index");
    out.write(kMagic, sizeof(kMagic));
    const uint32_t name_size = static_cast<uint32_t>(impl.model.name.size());
    WritePod(out, name_size);
    out.write(impl.model.name.data(), name_size);
    WritePod(out, static_cast<int32_t>(impl.model.dimension));
    WritePod(out, static_cast<uint64_t>(impl.options.exact_below));
    WritePod(out, static_cast<int32_t>(impl.options.algorithm));
    WritePod(out, static_cast<int32_t>(impl.options.kmeans_branching));
    WritePod(out, static_cast<int32_t>(impl.options.kmeans_iterations));
    WritePod(out, static_cast<int32_t>(impl.options.kdtree_trees));
    WritePod(out, static_cast<int32_t>(impl.options.checks));
    WritePod(out, static_cast<uint64_t>(impl.options.add_batch));
    WritePod(out, impl.options.max_removed_fraction);
    WritePod(out, static_cast<int32_t>(impl.options.hnsw_m));
    WritePod(out, static_cast<int32_t>(impl.options.hnsw_ef_construction));
    WritePod(out, static_cast<int32_t>(impl.options.hnsw_ef));
    WritePod(out, static_cast<uint8_t>(impl.options.hnsw_int8 ? 1 : 0));
    WritePod(out, impl.hnsw_scale);
    WritePod(out, source_version);
    WritePod(out, static_cast<uint64_t>(impl.live));
    WritePod(out, static_cast<uint8_t>(impl.has_ann() ? 1 : 0));
    WritePod(out, ann_hash);
    out.write(reinterpret_cast<const char*>(impl.row_id.data()),
              static_cast<std::streamsize>(impl.row_id.size() * sizeof(NodeId)));
    if (impl.live > 0) {
      out.write(reinterpret_cast<const char*>(impl.blocks.front().get()),
                static_cast<std::streamsize>(impl.live * impl.dimension * sizeof(float)));
    }
    if (!out) ThrowInputError(path, "cannot write the embedding index");
  }
  fs::remove(path + ".flann", error);
  fs::remove(path + ".hnsw", error);
  if (impl.has_ann()) fs::rename(ann_path + ".tmp", ann_path, error);
  fs::rename(temporary, path, error);
  if (error) ThrowInputError(path, "cannot write the embedding index: " + error.message());
}

EmbeddingIndex EmbeddingIndex::Load(const std::string& path, uint64_t* source_version) {
  std::ifstream in(path, std::ios::binary);
  if (!in) ThrowInputError(path, "cannot open the embedding index");
  char magic[sizeof(kMagic)];
  in.read(magic, sizeof(magic));
  const bool v1 = in && std::memcmp(magic, kMagicV1, sizeof(kMagicV1)) == 0;
  if (!in || (!v1 && std::memcmp(magic, kMagic, sizeof(kMagic)) != 0)) {
    ThrowInputError(path, "not an mcoo embedding index");
  }
  EmbeddingModel model;
  const uint32_t name_size = ReadPod<uint32_t>(in, path);
  if (name_size > 4096) ThrowInputError(path, "corrupt embedding index (model name)");
  model.name.resize(name_size);
  in.read(model.name.data(), name_size);
  model.dimension = ReadPod<int32_t>(in, path);
  EmbeddingIndexOptions options;
  options.exact_below = ReadPod<uint64_t>(in, path);
  const int32_t algorithm = ReadPod<int32_t>(in, path);
  options.kmeans_branching = ReadPod<int32_t>(in, path);
  options.kmeans_iterations = ReadPod<int32_t>(in, path);
  options.kdtree_trees = ReadPod<int32_t>(in, path);
  options.checks = ReadPod<int32_t>(in, path);
  options.add_batch = ReadPod<uint64_t>(in, path);
  options.max_removed_fraction = ReadPod<double>(in, path);
  if (!v1) {
    options.hnsw_m = ReadPod<int32_t>(in, path);
    options.hnsw_ef_construction = ReadPod<int32_t>(in, path);
    options.hnsw_ef = ReadPod<int32_t>(in, path);
    options.hnsw_int8 = ReadPod<uint8_t>(in, path) != 0;
  }
  const float hnsw_scale = v1 ? 0.0f : ReadPod<float>(in, path);
  const uint64_t version = ReadPod<uint64_t>(in, path);
  const uint64_t count = ReadPod<uint64_t>(in, path);
  const bool has_ann = ReadPod<uint8_t>(in, path) != 0;
  const uint64_t ann_hash = ReadPod<uint64_t>(in, path);
  if (algorithm < 0 || algorithm > static_cast<int32_t>(EmbeddingIndexAlgorithm::kHnsw)) {
    ThrowInputError(path, "corrupt embedding index (algorithm)");
  }
  options.algorithm = static_cast<EmbeddingIndexAlgorithm>(algorithm);
  try {
    model.Check();
    options.Check();
  } catch (const InputError& e) {
    ThrowInputError(path, std::string("corrupt embedding index (") + e.what() + ")");
  }
  std::error_code error;
  const uintmax_t file_size = fs::file_size(path, error);
  const uint64_t row_bytes =
      sizeof(NodeId) + static_cast<uint64_t>(model.dimension) * sizeof(float);
  if (error || count > file_size / row_bytes) {
    ThrowInputError(path, "corrupt embedding index (count " + std::to_string(count) + ")");
  }
  EmbeddingIndex index(model, options);
  Impl& impl = *index.impl_;
  impl.row_id.resize(count);
  in.read(reinterpret_cast<char*>(impl.row_id.data()),
          static_cast<std::streamsize>(count * sizeof(NodeId)));
  impl.blocks.push_back(std::make_unique<float[]>(std::max<uint64_t>(count, 1) * impl.dimension));
  float* data = impl.blocks.front().get();
  in.read(reinterpret_cast<char*>(data),
          static_cast<std::streamsize>(count * impl.dimension * sizeof(float)));
  if (!in) ThrowInputError(path, "corrupt embedding index (truncated)");
  impl.row_data.resize(count);
  for (size_t row = 0; row < count; ++row) {
    if (impl.row_id[row] == kInvalidNodeId || !impl.row_of.emplace(impl.row_id[row], row).second) {
      ThrowInputError(path, "corrupt embedding index (bad or repeated id)");
    }
    impl.row_data[row] = data + row * impl.dimension;
  }
  impl.live = count;
  impl.compact = true;
  const bool hnsw = options.algorithm == EmbeddingIndexAlgorithm::kHnsw;
  const std::string ann_path = path + (hnsw ? ".hnsw" : ".flann");
  if (has_ann && HashFile(ann_path) == ann_hash) {
    try {
      if (hnsw) {
        if (options.hnsw_int8 && !(hnsw_scale > 0.0f && std::isfinite(hnsw_scale))) {
          ThrowInputError(path, "corrupt embedding index (int8 scale)");
        }
        impl.hnsw_scale = hnsw_scale;
        impl.hnsw_space = std::make_unique<HnswSpace>(impl.dimension, options.hnsw_int8);
        impl.hnsw = std::make_unique<HnswIndex>(impl.hnsw_space.get(), ann_path, false, count);
        impl.hnsw->setEf(static_cast<size_t>(options.hnsw_ef));
      } else {
        impl.flann = std::make_unique<FlannIndex>(flann::Matrix<float>(data, count, impl.dimension),
                                                  flann::SavedIndexParams(ann_path));
      }
      impl.ann_rows = count;
    } catch (const std::exception& e) {
      ThrowInputError(ann_path, std::string("corrupt index: ") + e.what());
    }
  } else if (count >= options.exact_below) {
    // The index is missing or not the one saved with these vectors: the
    // vectors are the truth, rebuild it from them.
    impl.Rebuild();
  }
  if (source_version != nullptr) *source_version = version;
  return index;
}

}  // namespace mcoo
