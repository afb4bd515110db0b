#pragma once

#include <limits>
#include <vector>

#include "slam/features/feature_extractor.h"

namespace mcoo {

// Brute-force ORB matching between two images.
struct DescriptorMatchOptions {
  int max_distance = 50;     // Hamming distance above which a best match is rejected (of 256)
  double max_ratio = 0.8;    // Lowe ratio: best must be below max_ratio * second best
  bool mutual_check = true;  // keep only pairs that are each other's best match

  // Throws InputError naming the field that is out of range.
  void Check() const;
};

// The nearest and second-nearest Hamming distance among the candidates
// offered for one descriptor, for the distance and ratio tests.
struct NearestTwo {
  int index = -1;
  int best = std::numeric_limits<int>::max();
  int second = std::numeric_limits<int>::max();

  void Offer(int candidate, int distance) {
    if (distance < best) {
      second = best;
      best = distance;
      index = candidate;
    } else if (distance < second) {
      second = distance;
    }
  }
  // best <= max_distance and best < max_ratio * second (when there is one).
  bool Passes(int max_distance, double max_ratio) const {
    if (index < 0 || best > max_distance) return false;
    return second == std::numeric_limits<int>::max() ||
           static_cast<double>(best) < max_ratio * static_cast<double>(second);
  }
  bool Passes(const DescriptorMatchOptions& options) const {
    return Passes(options.max_distance, options.max_ratio);
  }
};

// A match between keypoint `index_a` of one image and `index_b` of another.
struct FeatureMatch {
  int index_a = 0;
  int index_b = 0;
  int distance = 0;  // Hamming distance
};

// Matches every feature of `a` to its nearest neighbour in `b` by Hamming
// distance, with the ratio test (against the second nearest) and optionally
// the mutual check. Sorted by index_a. Throws InputError for invalid options
// or descriptors that are not CV_8U with 32 columns, one row per keypoint.
std::vector<FeatureMatch> MatchDescriptors(const DescriptorMatchOptions& options,
                                           const CameraFeatures& a, const CameraFeatures& b);

}  // namespace mcoo
