#include "graph/index/embedding_index.h"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <set>

#include <gtest/gtest.h>

#include "graph/scene/example_scene.h"
#include "graph/util/error.h"
#include "test_util.h"

namespace mcoo {
namespace {

constexpr int kDimension = 64;
const EmbeddingModel kModel{"test-clip", kDimension};

std::vector<float> Row(const std::vector<float>& vectors, size_t row) {
  return std::vector<float>(vectors.begin() + static_cast<std::ptrdiff_t>(row * kDimension),
                            vectors.begin() + static_cast<std::ptrdiff_t>((row + 1) * kDimension));
}

std::vector<NodeId> Ids(size_t count, NodeId first = 1) {
  std::vector<NodeId> ids(count);
  for (size_t i = 0; i < count; ++i) ids[i] = first + i;
  return ids;
}

// `count` vectors and `query_count` held-out queries from one mixture.
std::pair<std::vector<float>, std::vector<float>> DataAndQueries(size_t count, size_t query_count,
                                                                 int clusters, uint64_t seed) {
  std::vector<float> all =
      ClusteredEmbeddings(count + query_count, kDimension, clusters, 0.6, seed);
  std::vector<float> queries(all.begin() + static_cast<std::ptrdiff_t>(count * kDimension),
                             all.end());
  all.resize(count * kDimension);
  return {all, queries};
}

// Mean fraction of the exact top k that the index returns.
double RecallAtK(const EmbeddingIndex& index, const std::vector<float>& queries, size_t k) {
  const size_t count = queries.size() / kDimension;
  double found = 0.0;
  for (size_t q = 0; q < count; ++q) {
    const std::vector<float> query = Row(queries, q);
    std::set<NodeId> exact;
    for (const EmbeddingHit& hit : index.SearchExact(query, k)) exact.insert(hit.id);
    for (const EmbeddingHit& hit : index.Search(query, k)) found += exact.count(hit.id);
  }
  return found / static_cast<double>(count * k);
}

TEST(EmbeddingIndexTest, SmallSetsAreSearchedExactly) {
  EmbeddingIndex index(kModel);
  const std::vector<float> vectors = ClusteredEmbeddings(500, kDimension, 10, 0.5, 1);
  index.AddBatch(Ids(500), vectors);
  EXPECT_FALSE(index.uses_approximate_index());
  EXPECT_EQ(index.size(), 500u);
  const std::vector<float> queries = ClusteredEmbeddings(20, kDimension, 10, 0.5, 2);
  for (size_t q = 0; q < 20; ++q) {
    const auto hits = index.Search(Row(queries, q), 10);
    const auto exact = index.SearchExact(Row(queries, q), 10);
    ASSERT_EQ(hits.size(), 10u);
    for (size_t i = 0; i < hits.size(); ++i) {
      EXPECT_EQ(hits[i].id, exact[i].id);
      if (i > 0) {
        EXPECT_GE(hits[i - 1].score, hits[i].score);
      }
    }
  }
  // A stored vector finds itself with cosine 1.
  const auto self = index.Search(Row(vectors, 17), 1);
  ASSERT_EQ(self.size(), 1u);
  EXPECT_EQ(self[0].id, 18u);
  EXPECT_NEAR(self[0].score, 1.0f, 1e-5);
  // Scale does not matter: vectors are normalized.
  std::vector<float> scaled = Row(vectors, 17);
  for (float& v : scaled) v *= 42.0f;
  EXPECT_EQ(index.Search(scaled, 1)[0].id, 18u);
  EXPECT_EQ(index.Search(Row(vectors, 0), 1000).size(), 500u);
  EXPECT_TRUE(index.Search(Row(vectors, 0), 0).empty());
}

TEST(EmbeddingIndexTest, ApproximateRecallAgainstBruteForce) {
  const auto [vectors, queries] = DataAndQueries(20000, 100, 200, 3);
  for (const EmbeddingIndexAlgorithm algorithm :
       {EmbeddingIndexAlgorithm::kKMeans, EmbeddingIndexAlgorithm::kKdTree,
        EmbeddingIndexAlgorithm::kHnsw}) {
    EmbeddingIndexOptions options;
    options.algorithm = algorithm;
    // kd-trees need more candidates than the k-means tree for the same recall.
    if (algorithm == EmbeddingIndexAlgorithm::kKdTree) options.checks = 4096;
    EmbeddingIndex index(kModel, options);
    index.AddBatch(Ids(20000), vectors);
    EXPECT_TRUE(index.uses_approximate_index());
    const double recall = RecallAtK(index, queries, 10);
    EXPECT_GE(recall, 0.95) << EmbeddingIndexAlgorithmName(algorithm);
    if (algorithm == EmbeddingIndexAlgorithm::kHnsw) {
      // A wider search list finds at least as much.
      index.SetHnswEf(128);
      EXPECT_GE(RecallAtK(index, queries, 10), recall - 1e-9);
      EXPECT_THROW(index.SetHnswEf(0), InputError);
      // The graph on float32 instead of int8 codes: the same recall or more,
      // and the same exact scores for what both find.
      options.hnsw_int8 = false;
      EmbeddingIndex floats(kModel, options);
      floats.AddBatch(Ids(20000), vectors);
      EXPECT_GE(RecallAtK(floats, queries, 10), 0.95);
      const auto a = index.Search(Row(queries, 0), 5);
      const auto b = floats.Search(Row(queries, 0), 5);
      ASSERT_EQ(a.size(), 5u);
      ASSERT_EQ(b.size(), 5u);
      EXPECT_EQ(a[0].id, b[0].id);
      EXPECT_FLOAT_EQ(a[0].score, b[0].score);
    }
  }
  for (const EmbeddingIndexAlgorithm algorithm :
       {EmbeddingIndexAlgorithm::kKMeans, EmbeddingIndexAlgorithm::kKdTree,
        EmbeddingIndexAlgorithm::kHnsw}) {
    EXPECT_EQ(ParseEmbeddingIndexAlgorithm(EmbeddingIndexAlgorithmName(algorithm)), algorithm);
  }
  EXPECT_FALSE(ParseEmbeddingIndexAlgorithm("annoy"));
}

class EmbeddingIndexAlgorithmTest : public ::testing::TestWithParam<EmbeddingIndexAlgorithm> {
 protected:
  EmbeddingIndexOptions Options() const {
    EmbeddingIndexOptions options;
    options.algorithm = GetParam();
    return options;
  }
};

INSTANTIATE_TEST_SUITE_P(Algorithms, EmbeddingIndexAlgorithmTest,
                         ::testing::Values(EmbeddingIndexAlgorithm::kKMeans,
                                           EmbeddingIndexAlgorithm::kHnsw),
                         [](const auto& info) { return EmbeddingIndexAlgorithmName(info.param); });

TEST_P(EmbeddingIndexAlgorithmTest, IncrementalAddsRemovalsAndReplacements) {
  const auto [vectors, queries] = DataAndQueries(12000, 50, 100, 5);
  EmbeddingIndex index(kModel, Options());
  std::vector<float> first(vectors.begin(), vectors.begin() + 8000 * kDimension);
  index.AddBatch(Ids(8000), first);
  ASSERT_TRUE(index.uses_approximate_index());
  // One at a time: they go through the exact buffer, then to FLANN in batches.
  for (size_t row = 8000; row < 12000; ++row) index.Add(row + 1, Row(vectors, row));
  EXPECT_EQ(index.size(), 12000u);
  for (size_t row : {8000u, 9023u, 10500u, 11999u}) {
    const auto hits = index.Search(Row(vectors, row), 1);
    ASSERT_EQ(hits.size(), 1u);
    EXPECT_EQ(hits[0].id, row + 1);
  }
  EXPECT_GE(RecallAtK(index, queries, 10), 0.95);

  // Removed vectors are never returned.
  for (NodeId id = 1; id <= 3000; ++id) ASSERT_TRUE(index.Remove(id));
  EXPECT_FALSE(index.Remove(1));
  EXPECT_EQ(index.size(), 9000u);
  for (size_t q = 0; q < 50; ++q) {
    for (const EmbeddingHit& hit : index.Search(Row(queries, q), 10)) EXPECT_GT(hit.id, 3000u);
  }
  EXPECT_GE(RecallAtK(index, queries, 10), 0.95);

  // Replacing a vector moves the node.
  index.Add(5000, Row(vectors, 0));
  EXPECT_EQ(index.size(), 9000u);
  EXPECT_EQ(index.Search(Row(vectors, 0), 1)[0].id, 5000u);
  EXPECT_NE(index.Search(Row(vectors, 4999), 1)[0].id, 5000u);
}

TEST(EmbeddingIndexTest, OtherModelsAndDimensionsAreRefused) {
  EmbeddingIndex index(kModel);
  index.AddBatch(Ids(10), ClusteredEmbeddings(10, kDimension, 2, 0.5, 7));
  const std::vector<float> query(kDimension, 1.0f);
  EXPECT_NO_THROW(index.Search(kModel, query, 3));
  try {
    index.Search(EmbeddingModel{"siglip", kDimension}, query, 3);
    FAIL() << "expected a model error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("test-clip (64-d)"), std::string::npos) << e.what();
  }
  EXPECT_THROW(index.Search(EmbeddingModel{"test-clip", 32}, query, 3), InputError);
  EXPECT_THROW(index.Search(std::vector<float>(32, 1.0f), 3), InputError);
  EXPECT_THROW(index.Add(99, std::vector<float>(65, 1.0f)), InputError);
  EXPECT_THROW(index.Add(99, std::vector<float>(kDimension, 0.0f)), InputError);
  EXPECT_THROW(index.AddBatch({1, 2}, std::vector<float>(kDimension, 1.0f)), InputError);
  EXPECT_EQ(index.size(), 10u);
  EXPECT_THROW(EmbeddingIndex(EmbeddingModel{"", 4}), InputError);
  EmbeddingIndexOptions bad;
  bad.checks = 0;
  EXPECT_THROW(EmbeddingIndex(kModel, bad), InputError);
}

TEST_P(EmbeddingIndexAlgorithmTest, SaveAndLoadGiveTheSameAnswers) {
  testing::TempDir dir;
  const std::string path = (dir / "objects.idx").string();
  const std::string graph_path =
      path + (GetParam() == EmbeddingIndexAlgorithm::kHnsw ? ".hnsw" : ".flann");
  const auto [vectors, queries] = DataAndQueries(6000, 20, 60, 8);
  EmbeddingIndex index(kModel, Options());
  index.AddBatch(Ids(6000, 100), vectors);
  index.Remove(150);  // forces a compaction on save
  index.Save(path, 7);
  EXPECT_TRUE(std::filesystem::exists(graph_path));
  uint64_t version = 0;
  const EmbeddingIndex loaded = EmbeddingIndex::Load(path, &version);
  EXPECT_EQ(version, 7u);
  EXPECT_EQ(loaded.model(), kModel);
  EXPECT_EQ(loaded.size(), 5999u);
  EXPECT_TRUE(loaded.uses_approximate_index());
  EXPECT_EQ(loaded.options().algorithm, GetParam());
  EXPECT_FALSE(loaded.Contains(150));
  for (size_t q = 0; q < 20; ++q) {
    const auto a = index.Search(Row(queries, q), 10);
    const auto b = loaded.Search(Row(queries, q), 10);
    ASSERT_EQ(a.size(), b.size());
    for (size_t i = 0; i < a.size(); ++i) EXPECT_EQ(a[i].id, b[i].id);
  }
  // A missing tree or graph, or that of another dataset, is rebuilt from
  // the vectors.
  std::filesystem::remove(graph_path);
  EXPECT_TRUE(EmbeddingIndex::Load(path).uses_approximate_index());
  EmbeddingIndex other(kModel, Options());
  other.AddBatch(Ids(5000), ClusteredEmbeddings(5000, kDimension, 10, 0.6, 10));
  const std::string other_path = (dir / "other.idx").string();
  other.Save(other_path);
  std::filesystem::copy_file(other_path + graph_path.substr(path.size()), graph_path);
  const EmbeddingIndex rebuilt = EmbeddingIndex::Load(path);
  EXPECT_EQ(rebuilt.Search(Row(vectors, 10), 1)[0].id, 110u);
  EXPECT_GE(RecallAtK(rebuilt, queries, 10), 0.95);
  // A garbled tree or graph file is not handed to the library (its hash is
  // not the one saved with the vectors): the index is rebuilt.
  testing::WriteFile(graph_path, std::string(4096, '\x7f'));
  EXPECT_GE(RecallAtK(EmbeddingIndex::Load(path), queries, 10), 0.95);
  // A garbled vector file is refused.
  testing::WriteFile(path, "MCOOEIX2 garbage");
  EXPECT_THROW(EmbeddingIndex::Load(path), InputError);
  testing::WriteFile(path, "not an index at all");
  EXPECT_THROW(EmbeddingIndex::Load(path), InputError);
  EXPECT_THROW(EmbeddingIndex::Load((dir / "missing.idx").string()), InputError);
}

// Files of the first format (no HNSW fields) still load.
TEST(EmbeddingIndexTest, LoadsTheFirstFileFormat) {
  testing::TempDir dir;
  const std::string path = (dir / "v1.idx").string();
  const std::vector<float> vectors = ClusteredEmbeddings(3, kDimension, 1, 0.5, 11);
  {
    std::ofstream out(path, std::ios::binary);
    const auto pod = [&](const auto& value) {
      out.write(reinterpret_cast<const char*>(&value), sizeof(value));
    };
    out.write("MCOOEIX1", 8);
    pod(static_cast<uint32_t>(kModel.name.size()));
    out.write(kModel.name.data(), static_cast<std::streamsize>(kModel.name.size()));
    pod(static_cast<int32_t>(kDimension));
    pod(static_cast<uint64_t>(4096));  // exact_below
    pod(static_cast<int32_t>(0));      // k-means
    for (const int32_t value : {32, 2, 8, 1024}) pod(value);
    pod(static_cast<uint64_t>(1024));  // add_batch
    pod(0.25);                         // max_removed_fraction
    pod(static_cast<uint64_t>(4));     // source version
    pod(static_cast<uint64_t>(3));     // vectors
    pod(static_cast<uint8_t>(0));      // no tree
    pod(static_cast<uint64_t>(0));
    for (const NodeId id : {NodeId{7}, NodeId{8}, NodeId{9}}) pod(id);
    out.write(reinterpret_cast<const char*>(vectors.data()),
              static_cast<std::streamsize>(vectors.size() * sizeof(float)));
  }
  uint64_t version = 0;
  const EmbeddingIndex loaded = EmbeddingIndex::Load(path, &version);
  EXPECT_EQ(version, 4u);
  EXPECT_EQ(loaded.size(), 3u);
  EXPECT_EQ(loaded.options().algorithm, EmbeddingIndexAlgorithm::kKMeans);
  EXPECT_EQ(loaded.Search(Row(vectors, 1), 1)[0].id, 8u);
}

TEST(EmbeddingIndexTest, FromGraphIndexesEmbeddedNodes) {
  const SceneGraph graph = MakeExampleScene();
  const EmbeddingIndex all = EmbeddingIndex::FromGraph(graph);
  EXPECT_EQ(all.size(),
            graph.CountOfType(NodeType::kObject) + graph.CountOfType(NodeType::kSegment));
  const EmbeddingIndex objects = EmbeddingIndex::FromGraph(graph, {}, {NodeType::kObject});
  EXPECT_EQ(objects.size(), graph.CountOfType(NodeType::kObject));
  const NodeId first = graph.NodesOfType(NodeType::kObject).front();
  const auto hits = objects.Search(graph.GetNode(first).embedding, 1);
  ASSERT_EQ(hits.size(), 1u);
  EXPECT_EQ(hits[0].id, first);
  EXPECT_THROW(EmbeddingIndex::FromGraph(SceneGraph()), InputError);
}

}  // namespace
}  // namespace mcoo
