#pragma once

// Object embeddings from the detections' open-vocabulary features: each
// detection's CLIP-style vector (its fused `embedding`, else its crop
// embeddings combined), and an object's vector fused from those of all its
// observations, robust to the few that show something else (a tracker's
// identity swap, a false detection joined to the object, a crop that is
// mostly occluder).

#include <string>
#include <vector>

#include "slam/sequence/perception.h"

namespace mcoo::objects {

struct EmbeddingFusionOptions {
  // Crop embeddings (used when a detection has no fused `embedding`) are
  // combined with these weights: the bbox crop holds background, the
  // masked crops the object itself.
  double full_crop_weight = 0.25;
  double masked_crop_weight = 0.5;
  double masked_no_bg_crop_weight = 0.25;
  // An observation whose cosine to the fused vector lies more than this
  // many robust standard deviations (1.4826 MAD) below the median cosine is
  // an outlier ...
  double outlier_sigmas = 3.0;
  // ... and never closer to the median than this (identical views have a
  // MAD of 0).
  double min_outlier_margin = 0.05;
  // Rounds of re-fusing over the inliers.
  int iterations = 3;

  // Throws InputError naming the field that is out of range.
  void Check() const;
};

// A detection's embedding, unit length: its `embedding`, else the weighted
// sum of its crop embeddings (each normalized first); empty when it has
// none, or when the vector is zero or not finite.
std::vector<float> DetectionEmbedding(const Detection& detection,
                                      const EmbeddingFusionOptions& options = {});

// The cosine of two vectors of one length; 0 when either is zero.
double EmbeddingCosine(const std::vector<float>& a, const std::vector<float>& b);

struct FusedEmbedding {
  std::vector<float> embedding;  // unit length; empty when no vector was given
  int used = 0;                  // vectors fused (inliers)
  int outliers = 0;              // vectors left out
  double mean_cosine = 0.0;      // inliers' mean cosine to `embedding`
};

// Fuses unit vectors (empty ones skipped) of one dimension with
// non-negative weights (a detection's score): the weighted mean direction,
// then, `iterations` times, the same over the vectors whose cosine to it
// passes the outlier test. Vectors of another dimension than the first
// non-empty one are skipped and counted as outliers.
FusedEmbedding FuseEmbeddings(const std::vector<const std::vector<float>*>& vectors,
                              const std::vector<double>& weights,
                              const EmbeddingFusionOptions& options = {});

}  // namespace mcoo::objects
