#pragma once

#include <vector>

#include <Eigen/Core>
#include <opencv2/core/types.hpp>

namespace mcoo {

// A uniform grid over one image that buckets keypoint indices by pixel, so
// that the keypoints near a predicted projection are found without scanning
// the whole image. Keypoints outside the image go to the border cells.
class KeypointGrid {
 public:
  // Throws InputError for a non-positive image size or cell size.
  KeypointGrid(const std::vector<cv::KeyPoint>& keypoints, int width, int height,
               double cell_size_px = 16.0);

  // Indices of the keypoints within `radius_px` of `pixel`, ascending.
  std::vector<int> Query(const Eigen::Vector2d& pixel, double radius_px) const;
  // The same into `found` (cleared first), reusing its storage.
  void Query(const Eigen::Vector2d& pixel, double radius_px, std::vector<int>* found) const;

  int cols() const { return cols_; }
  int rows() const { return rows_; }

 private:
  int CellCol(double x) const;
  int CellRow(double y) const;
  size_t CellIndex(int col, int row) const;

  std::vector<Eigen::Vector2d> pixels_;
  double cell_size_px_;
  int cols_;
  int rows_;
  std::vector<std::vector<int>> cells_;  // row-major, keypoint indices
};

}  // namespace mcoo
