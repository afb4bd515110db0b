#pragma once

#include <cstdint>
#include <vector>

#include <opencv2/core/mat.hpp>

namespace mcoo {

// Bytes of one ORB descriptor (256 bits).
inline constexpr int kOrbDescriptorBytes = 32;

// Hamming distance between two 32-byte ORB descriptors.
int HammingDistance(const uint8_t* a, const uint8_t* b);

// Hamming distance between row `row_a` of `a` and row `row_b` of `b` (CV_8U,
// 32 columns each).
int HammingDistance(const cv::Mat& a, int row_a, const cv::Mat& b, int row_b);

// The index of the descriptor whose median Hamming distance to all the
// others is smallest (as ORB-SLAM chooses a map point's reference
// descriptor); the lowest index wins ties. -1 for an empty list.
int MedianBestDescriptorIndex(const std::vector<const uint8_t*>& descriptors);

// Throws InputError naming `input` unless `descriptors` is empty or a CV_8U
// matrix with 32 columns and `rows` rows (rows < 0: any number).
void CheckOrbDescriptors(const cv::Mat& descriptors, int rows, const char* input);

}  // namespace mcoo
