// Detection embeddings and their fusion into one embedding per object.
#include "slam/objects/object_embedding.h"

#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "test_util.h"

#include "graph/util/error.h"

namespace mcoo::objects {
namespace {

double Norm(const std::vector<float>& a) {
  double n = 0.0;
  for (const float v : a) n += static_cast<double>(v) * v;
  return std::sqrt(n);
}

std::vector<float> Unit(int dimension, int axis) {
  std::vector<float> v(static_cast<size_t>(dimension), 0.0f);
  v[static_cast<size_t>(axis)] = 1.0f;
  return v;
}

// `base` plus Gaussian noise of total norm ~`spread`, not normalized.
std::vector<float> Noisy(const std::vector<float>& base, double spread, std::mt19937* rng) {
  std::normal_distribution<double> normal(0.0, spread / std::sqrt(double(base.size())));
  std::vector<float> v = base;
  for (float& x : v) x += static_cast<float>(normal(*rng));
  return v;
}

std::vector<const std::vector<float>*> Pointers(const std::vector<std::vector<float>>& vectors) {
  std::vector<const std::vector<float>*> pointers;
  for (const auto& v : vectors) pointers.push_back(&v);
  return pointers;
}

TEST(EmbeddingCosine, AnalyticCases) {
  // 60 degrees apart, one of them scaled: 0.5; scale does not matter.
  EXPECT_NEAR(EmbeddingCosine({1.0f, 0.0f, 0.0f}, {0.5f, 0.5f * std::sqrt(3.0f), 0.0f}), 0.5, 1e-6);
  EXPECT_NEAR(EmbeddingCosine({3.0f, 4.0f}, {-6.0f, -8.0f}), -1.0, 1e-12);
  EXPECT_NEAR(EmbeddingCosine({1.0f, 2.0f, 3.0f}, {-3.0f, 0.0f, 1.0f}), 0.0, 1e-12);
  // A zero vector has no direction: 0, not NaN.
  EXPECT_EQ(EmbeddingCosine({0.0f, 0.0f}, {1.0f, 0.0f}), 0.0);
}

TEST(DetectionEmbedding, NormalizesTheFusedVectorElseCombinesTheCrops) {
  Detection detection;
  detection.embedding = {3.0f, 4.0f};
  std::vector<float> e = DetectionEmbedding(detection);
  ASSERT_EQ(e.size(), 2u);
  EXPECT_NEAR(e[0], 0.6, 1e-6);
  EXPECT_NEAR(e[1], 0.8, 1e-6);

  // Crops only: each normalized, then weighted 0.25 / 0.5 / 0.25.
  detection.embedding.clear();
  detection.crop_embeddings = CropEmbeddings{{2.0f, 0.0f}, {0.0f, 5.0f}, {}};
  e = DetectionEmbedding(detection);
  ASSERT_EQ(e.size(), 2u);
  EXPECT_NEAR(e[1] / e[0], 2.0, 1e-6);
  EXPECT_NEAR(Norm(e), 1.0, 1e-6);
  EmbeddingFusionOptions options;
  options.masked_crop_weight = 0.0;
  e = DetectionEmbedding(detection, options);
  EXPECT_NEAR(e[0], 1.0, 1e-6);  // the full crop alone

  // Nothing usable: no vectors, a zero vector, a NaN.
  EXPECT_TRUE(DetectionEmbedding(Detection{}).empty());
  Detection zero;
  zero.embedding = {0.0f, 0.0f, 0.0f};
  EXPECT_TRUE(DetectionEmbedding(zero).empty());
  Detection nan;
  nan.embedding = {1.0f, std::numeric_limits<float>::quiet_NaN()};
  EXPECT_TRUE(DetectionEmbedding(nan).empty());
}

TEST(FuseEmbeddings, WeightedMeanDirection) {
  const std::vector<std::vector<float>> vectors = {{1.0f, 0.0f}, {0.0f, 2.0f}};
  FusedEmbedding fused = FuseEmbeddings(Pointers(vectors), {1.0, 1.0});
  ASSERT_EQ(fused.embedding.size(), 2u);
  EXPECT_NEAR(fused.embedding[0], std::sqrt(0.5), 1e-6);  // unit vectors, equal weights
  EXPECT_NEAR(fused.embedding[1], std::sqrt(0.5), 1e-6);
  EXPECT_EQ(fused.used, 2);
  EXPECT_EQ(fused.outliers, 0);
  EXPECT_NEAR(fused.mean_cosine, std::sqrt(0.5), 1e-6);
  // Weight 3 : 1 -> direction (3, 1).
  fused = FuseEmbeddings(Pointers(vectors), {3.0, 1.0});
  EXPECT_NEAR(fused.embedding[1] / fused.embedding[0], 1.0 / 3.0, 1e-6);
  // No positive weight: all count the same; missing weights are 1.
  fused = FuseEmbeddings(Pointers(vectors), {0.0, std::nan("")});
  EXPECT_NEAR(fused.embedding[1] / fused.embedding[0], 1.0, 1e-6);
  fused = FuseEmbeddings(Pointers(vectors), {});
  EXPECT_NEAR(fused.embedding[1] / fused.embedding[0], 1.0, 1e-6);
}

TEST(FuseEmbeddings, LeavesOutViewsOfSomethingElse) {
  std::mt19937 rng(3);
  const std::vector<float> object = Unit(64, 0);
  const std::vector<float> other = Unit(64, 1);  // a swapped track's object, or background
  std::vector<std::vector<float>> vectors;
  for (int i = 0; i < 12; ++i) vectors.push_back(Noisy(object, 0.3, &rng));
  for (int i = 0; i < 4; ++i) vectors.push_back(Noisy(other, 0.3, &rng));
  const std::vector<double> weights(vectors.size(), 0.8);
  const FusedEmbedding fused = FuseEmbeddings(Pointers(vectors), weights);
  EXPECT_EQ(fused.used, 12);
  EXPECT_EQ(fused.outliers, 4);
  EXPECT_GT(EmbeddingCosine(fused.embedding, object), 0.99);
  EXPECT_GT(fused.mean_cosine, 0.9);
  // The plain mean is pulled towards the other object.
  EmbeddingFusionOptions plain;
  plain.iterations = 0;
  const FusedEmbedding mean = FuseEmbeddings(Pointers(vectors), weights, plain);
  EXPECT_EQ(mean.outliers, 0);
  EXPECT_LT(EmbeddingCosine(mean.embedding, object), 0.97);
  EXPECT_GT(EmbeddingCosine(mean.embedding, other), 0.25);
}

TEST(FuseEmbeddings, KeepsAllOfConsistentViews) {
  // Identical or near-identical views (MAD ~0) are no reason to drop any.
  std::mt19937 rng(9);
  const std::vector<float> object = Unit(32, 5);
  std::vector<std::vector<float>> vectors(5, object);
  for (int i = 0; i < 5; ++i) vectors.push_back(Noisy(object, 0.05, &rng));
  const FusedEmbedding fused = FuseEmbeddings(Pointers(vectors), {});
  EXPECT_EQ(fused.used, 10);
  EXPECT_EQ(fused.outliers, 0);
  EXPECT_GT(EmbeddingCosine(fused.embedding, object), 0.999);
}

TEST(FuseEmbeddings, SkipsEmptyAndOtherDimensions) {
  const std::vector<float> a = {0.0f, 1.0f, 0.0f};
  const std::vector<float> wrong = {1.0f, 0.0f};
  const std::vector<float> none;
  const FusedEmbedding fused = FuseEmbeddings({nullptr, &none, &a, &wrong, &a}, {});
  EXPECT_EQ(fused.embedding, a);
  EXPECT_EQ(fused.used, 2);
  EXPECT_EQ(fused.outliers, 1);  // the 2-d one
  EXPECT_TRUE(FuseEmbeddings({}, {}).embedding.empty());
  EXPECT_TRUE(FuseEmbeddings({nullptr, &none}, {}).embedding.empty());
}

TEST(FuseEmbeddings, OptionsAreChecked) {
  EmbeddingFusionOptions options;
  EXPECT_NO_THROW(options.Check());
  options.masked_crop_weight = -1.0;
  EXPECT_THROW(options.Check(), InputError);
  options = {};
  options.full_crop_weight = options.masked_crop_weight = options.masked_no_bg_crop_weight = 0.0;
  EXPECT_THROW(options.Check(), InputError);
  options = {};
  options.outlier_sigmas = 0.0;
  EXPECT_THROW(options.Check(), InputError);
  options = {};
  options.iterations = -1;
  EXPECT_THROW(options.Check(), InputError);
}

}  // namespace
}  // namespace mcoo::objects
