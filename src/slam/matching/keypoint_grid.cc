#include "slam/matching/keypoint_grid.h"

#include <algorithm>
#include <cmath>

#include "graph/util/error.h"

namespace mcoo {

KeypointGrid::KeypointGrid(const std::vector<cv::KeyPoint>& keypoints, int width, int height,
                           double cell_size_px)
    : cell_size_px_(cell_size_px) {
  if (width <= 0 || height <= 0) ThrowInputError("keypoint grid", "image size must be positive");
  if (!(cell_size_px > 0.0)) ThrowInputError("cell_size_px", "must be positive");
  cols_ = std::max(1, static_cast<int>(std::ceil(width / cell_size_px)));
  rows_ = std::max(1, static_cast<int>(std::ceil(height / cell_size_px)));
  cells_.resize(static_cast<size_t>(cols_) * static_cast<size_t>(rows_));
  pixels_.reserve(keypoints.size());
  for (size_t i = 0; i < keypoints.size(); ++i) {
    const Eigen::Vector2d pixel(keypoints[i].pt.x, keypoints[i].pt.y);
    pixels_.push_back(pixel);
    cells_[CellIndex(CellCol(pixel.x()), CellRow(pixel.y()))].push_back(static_cast<int>(i));
  }
}

size_t KeypointGrid::CellIndex(int col, int row) const {
  return static_cast<size_t>(row) * static_cast<size_t>(cols_) + static_cast<size_t>(col);
}

int KeypointGrid::CellCol(double x) const {
  if (!(x >= 0.0)) return 0;
  return std::min(cols_ - 1, static_cast<int>(x / cell_size_px_));
}

int KeypointGrid::CellRow(double y) const {
  if (!(y >= 0.0)) return 0;
  return std::min(rows_ - 1, static_cast<int>(y / cell_size_px_));
}

std::vector<int> KeypointGrid::Query(const Eigen::Vector2d& pixel, double radius_px) const {
  std::vector<int> found;
  Query(pixel, radius_px, &found);
  return found;
}

void KeypointGrid::Query(const Eigen::Vector2d& pixel, double radius_px,
                         std::vector<int>* found) const {
  found->clear();
  if (!(radius_px >= 0.0) || !pixel.allFinite()) return;
  const int col_min = CellCol(pixel.x() - radius_px);
  const int col_max = CellCol(pixel.x() + radius_px);
  const int row_min = CellRow(pixel.y() - radius_px);
  const int row_max = CellRow(pixel.y() + radius_px);
  const double radius_sq = radius_px * radius_px;
  for (int row = row_min; row <= row_max; ++row) {
    for (int col = col_min; col <= col_max; ++col) {
      for (int index : cells_[CellIndex(col, row)]) {
        if ((pixels_[static_cast<size_t>(index)] - pixel).squaredNorm() <= radius_sq) {
          found->push_back(index);
        }
      }
    }
  }
  std::sort(found->begin(), found->end());
}

}  // namespace mcoo
