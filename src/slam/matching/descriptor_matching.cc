#include "slam/matching/descriptor_matching.h"

#include <limits>

#include "graph/util/error.h"
#include "slam/matching/hamming.h"

namespace mcoo {
namespace {

constexpr int kMaxHamming = 8 * kOrbDescriptorBytes;

}  // namespace

void DescriptorMatchOptions::Check() const {
  if (max_distance < 0 || max_distance > kMaxHamming) {
    ThrowInputError("max_distance", "must be in [0, 256]");
  }
  if (!(max_ratio > 0.0 && max_ratio <= 1.0)) ThrowInputError("max_ratio", "must be in (0, 1]");
}

std::vector<FeatureMatch> MatchDescriptors(const DescriptorMatchOptions& options,
                                           const CameraFeatures& a, const CameraFeatures& b) {
  options.Check();
  CheckOrbDescriptors(a.descriptors, static_cast<int>(a.size()), "features a");
  CheckOrbDescriptors(b.descriptors, static_cast<int>(b.size()), "features b");
  const int count_a = static_cast<int>(a.size());
  const int count_b = static_cast<int>(b.size());
  std::vector<FeatureMatch> matches;
  if (count_a == 0 || count_b == 0) return matches;

  std::vector<NearestTwo> nearest_in_b(static_cast<size_t>(count_a));
  std::vector<NearestTwo> nearest_in_a(static_cast<size_t>(count_b));
  for (int i = 0; i < count_a; ++i) {
    const uint8_t* descriptor_a = a.descriptors.ptr<uint8_t>(i);
    for (int j = 0; j < count_b; ++j) {
      const int distance = HammingDistance(descriptor_a, b.descriptors.ptr<uint8_t>(j));
      nearest_in_b[static_cast<size_t>(i)].Offer(j, distance);
      if (options.mutual_check) nearest_in_a[static_cast<size_t>(j)].Offer(i, distance);
    }
  }
  for (int i = 0; i < count_a; ++i) {
    const NearestTwo& nearest = nearest_in_b[static_cast<size_t>(i)];
    if (!nearest.Passes(options)) continue;
    if (options.mutual_check && nearest_in_a[static_cast<size_t>(nearest.index)].index != i) {
      continue;
    }
    matches.push_back({i, nearest.index, nearest.best});
  }
  return matches;
}

}  // namespace mcoo
