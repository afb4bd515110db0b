#include "slam/matching/hamming.h"

#include <algorithm>
#include <limits>
#include <string>

#include <opencv2/core/hal/hal.hpp>

#include "graph/util/error.h"

namespace mcoo {

int HammingDistance(const uint8_t* a, const uint8_t* b) {
  return cv::hal::normHamming(a, b, kOrbDescriptorBytes);
}

int HammingDistance(const cv::Mat& a, int row_a, const cv::Mat& b, int row_b) {
  return HammingDistance(a.ptr<uint8_t>(row_a), b.ptr<uint8_t>(row_b));
}

int MedianBestDescriptorIndex(const std::vector<const uint8_t*>& descriptors) {
  const size_t count = descriptors.size();
  if (count == 0) return -1;
  std::vector<std::vector<int>> distances(count, std::vector<int>(count, 0));
  for (size_t i = 0; i < count; ++i) {
    for (size_t j = i + 1; j < count; ++j) {
      distances[i][j] = distances[j][i] = HammingDistance(descriptors[i], descriptors[j]);
    }
  }
  int best_index = 0;
  int best_median = std::numeric_limits<int>::max();
  for (size_t i = 0; i < count; ++i) {
    std::vector<int>& row = distances[i];
    std::sort(row.begin(), row.end());
    const int median = row[(count - 1) / 2];
    if (median < best_median) {
      best_median = median;
      best_index = static_cast<int>(i);
    }
  }
  return best_index;
}

void CheckOrbDescriptors(const cv::Mat& descriptors, int rows, const char* input) {
  if (descriptors.empty()) {
    if (rows > 0) {
      ThrowInputError(input, "expected " + std::to_string(rows) + " descriptors, got none");
    }
    return;
  }
  if (descriptors.type() != CV_8U || descriptors.cols != kOrbDescriptorBytes) {
    ThrowInputError(input, "descriptors must be CV_8U with 32 columns");
  }
  if (rows >= 0 && descriptors.rows != rows) {
    ThrowInputError(input, "expected " + std::to_string(rows) + " descriptors, got " +
                               std::to_string(descriptors.rows));
  }
}

}  // namespace mcoo
