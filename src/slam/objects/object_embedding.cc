#include "slam/objects/object_embedding.h"

#include <algorithm>
#include <cmath>

#include "graph/util/error.h"

namespace mcoo::objects {
namespace {

// Adds weight * unit(vector) to `sum`; false when the vector is zero or not finite.
bool AddUnit(const std::vector<float>& vector, double weight, std::vector<double>* sum) {
  double norm2 = 0.0;
  for (const float value : vector) norm2 += static_cast<double>(value) * value;
  if (!(std::isfinite(norm2) && norm2 > 0.0)) return false;
  const double scale = weight / std::sqrt(norm2);
  for (size_t i = 0; i < vector.size(); ++i) (*sum)[i] += scale * vector[i];
  return true;
}

// `sum` as a unit float vector; empty when it is zero or not finite.
std::vector<float> Unit(const std::vector<double>& sum) {
  double norm2 = 0.0;
  for (const double value : sum) norm2 += value * value;
  if (!(std::isfinite(norm2) && norm2 > 0.0)) return {};
  const double inverse = 1.0 / std::sqrt(norm2);
  std::vector<float> unit(sum.size());
  for (size_t i = 0; i < sum.size(); ++i) unit[i] = static_cast<float>(sum[i] * inverse);
  return unit;
}

double Median(std::vector<double> values) {
  const size_t mid = values.size() / 2;
  std::nth_element(values.begin(), values.begin() + static_cast<std::ptrdiff_t>(mid), values.end());
  double median = values[mid];
  if (values.size() % 2 == 0) {
    median = 0.5 * (median + *std::max_element(values.begin(),
                                               values.begin() + static_cast<std::ptrdiff_t>(mid)));
  }
  return median;
}

}  // namespace

double EmbeddingCosine(const std::vector<float>& a, const std::vector<float>& b) {
  double dot = 0.0;
  double na = 0.0;
  double nb = 0.0;
  for (size_t i = 0; i < a.size() && i < b.size(); ++i) {
    dot += static_cast<double>(a[i]) * b[i];
    na += static_cast<double>(a[i]) * a[i];
    nb += static_cast<double>(b[i]) * b[i];
  }
  return na > 0.0 && nb > 0.0 ? dot / std::sqrt(na * nb) : 0.0;
}

void EmbeddingFusionOptions::Check() const {
  for (const auto& [name, weight] :
       {std::pair<const char*, double>{"embedding.full_crop_weight", full_crop_weight},
        {"embedding.masked_crop_weight", masked_crop_weight},
        {"embedding.masked_no_bg_crop_weight", masked_no_bg_crop_weight}}) {
    if (!(std::isfinite(weight) && weight >= 0.0)) {
      ThrowInputError(name, "must be a finite weight >= 0");
    }
  }
  if (!(full_crop_weight + masked_crop_weight + masked_no_bg_crop_weight > 0.0)) {
    ThrowInputError("embedding.crop weights", "at least one must be > 0");
  }
  if (!(std::isfinite(outlier_sigmas) && outlier_sigmas > 0.0)) {
    ThrowInputError("embedding.outlier_sigmas", "must be a finite number > 0");
  }
  if (!(std::isfinite(min_outlier_margin) && min_outlier_margin >= 0.0 &&
        min_outlier_margin <= 2.0)) {
    ThrowInputError("embedding.min_outlier_margin", "must be in [0, 2]");
  }
  if (iterations < 0 || iterations > 100)
    ThrowInputError("embedding.iterations", "must be in [0, 100]");
}

std::vector<float> DetectionEmbedding(const Detection& detection,
                                      const EmbeddingFusionOptions& options) {
  if (!detection.embedding.empty()) {
    std::vector<double> sum(detection.embedding.size(), 0.0);
    if (!AddUnit(detection.embedding, 1.0, &sum)) return {};
    return Unit(sum);
  }
  if (!detection.crop_embeddings) return {};
  const CropEmbeddings& crops = *detection.crop_embeddings;
  size_t dimension = 0;
  for (const std::vector<float>* crop : {&crops.full, &crops.masked, &crops.masked_no_bg}) {
    if (!crop->empty()) dimension = crop->size();
  }
  if (dimension == 0) return {};
  std::vector<double> sum(dimension, 0.0);
  bool any = false;
  for (const auto& [crop, weight] :
       {std::pair<const std::vector<float>*, double>{&crops.full, options.full_crop_weight},
        {&crops.masked, options.masked_crop_weight},
        {&crops.masked_no_bg, options.masked_no_bg_crop_weight}}) {
    if (crop->empty() || weight <= 0.0) continue;
    if (crop->size() != dimension) return {};  // the validator refuses this
    if (!AddUnit(*crop, weight, &sum)) return {};
    any = true;
  }
  return any ? Unit(sum) : std::vector<float>{};
}

FusedEmbedding FuseEmbeddings(const std::vector<const std::vector<float>*>& vectors,
                              const std::vector<double>& weights,
                              const EmbeddingFusionOptions& options) {
  FusedEmbedding fused;
  size_t dimension = 0;
  for (const std::vector<float>* vector : vectors) {
    if (vector != nullptr && !vector->empty()) {
      dimension = vector->size();
      break;
    }
  }
  if (dimension == 0) return fused;
  // Usable vectors and their weights (all equal when none is positive).
  std::vector<size_t> members;
  double total_weight = 0.0;
  for (size_t i = 0; i < vectors.size(); ++i) {
    const std::vector<float>* vector = vectors[i];
    if (vector == nullptr || vector->empty()) continue;
    if (vector->size() != dimension) {
      ++fused.outliers;
      continue;
    }
    members.push_back(i);
    const double weight = i < weights.size() ? weights[i] : 1.0;
    if (std::isfinite(weight) && weight > 0.0) total_weight += weight;
  }
  const auto weight_of = [&](size_t i) {
    const double weight = i < weights.size() ? weights[i] : 1.0;
    if (total_weight <= 0.0) return 1.0;
    return std::isfinite(weight) && weight > 0.0 ? weight : 0.0;
  };
  const auto mean_of = [&](const std::vector<size_t>& subset) {
    std::vector<double> sum(dimension, 0.0);
    for (const size_t i : subset) AddUnit(*vectors[i], weight_of(i), &sum);
    return Unit(sum);
  };

  std::vector<size_t> inliers = members;
  std::vector<float> mean = mean_of(inliers);
  for (int round = 0; round < options.iterations && !mean.empty() && members.size() > 2; ++round) {
    std::vector<double> cosines;
    cosines.reserve(members.size());
    for (const size_t i : members) cosines.push_back(EmbeddingCosine(mean, *vectors[i]));
    const double median = Median(cosines);
    std::vector<double> deviations;
    deviations.reserve(cosines.size());
    for (const double c : cosines) deviations.push_back(std::abs(c - median));
    const double margin =
        std::max(options.min_outlier_margin, options.outlier_sigmas * 1.4826 * Median(deviations));
    std::vector<size_t> kept;
    for (size_t m = 0; m < members.size(); ++m) {
      if (cosines[m] >= median - margin) kept.push_back(members[m]);
    }
    if (kept.empty() || kept == inliers) break;
    std::vector<float> kept_mean = mean_of(kept);
    if (kept_mean.empty()) break;  // the inliers all weigh 0: keep the last mean
    inliers = std::move(kept);
    mean = std::move(kept_mean);
  }
  if (mean.empty()) {
    fused.outliers += static_cast<int>(members.size());
    return fused;
  }
  fused.embedding = std::move(mean);
  fused.used = static_cast<int>(inliers.size());
  fused.outliers += static_cast<int>(members.size() - inliers.size());
  double sum = 0.0;
  for (const size_t i : inliers) sum += EmbeddingCosine(fused.embedding, *vectors[i]);
  fused.mean_cosine = sum / static_cast<double>(inliers.size());
  return fused;
}

}  // namespace mcoo::objects
