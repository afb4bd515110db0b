#include "slam/features/feature_extractor.h"

#include <algorithm>
#include <cmath>
#include <numeric>

#include <opencv2/features2d.hpp>

#include "graph/util/error.h"

namespace mcoo {

void FeatureExtractorOptions::Check() const {
  if (max_features < 1 || max_features > 100000) {
    ThrowInputError("features.max_features", "must be in [1, 100000]");
  }
  if (grid_cols < 1 || grid_cols > 64) ThrowInputError("features.grid_cols", "must be in [1, 64]");
  if (grid_rows < 1 || grid_rows > 64) ThrowInputError("features.grid_rows", "must be in [1, 64]");
  if (candidates_factor < 1 || candidates_factor > 50) {
    ThrowInputError("features.candidates_factor", "must be in [1, 50]");
  }
  if (pyramid_levels < 1 || pyramid_levels > 16) {
    ThrowInputError("features.pyramid_levels", "must be in [1, 16]");
  }
  if (!(scale_factor > 1.0 && scale_factor <= 2.0)) {
    ThrowInputError("features.scale_factor", "must be in (1, 2]");
  }
  if (fast_threshold < 1 || fast_threshold > 255) {
    ThrowInputError("features.fast_threshold", "must be in [1, 255]");
  }
  if (min_fast_threshold < 1 || min_fast_threshold > fast_threshold) {
    ThrowInputError("features.min_fast_threshold", "must be in [1, fast_threshold]");
  }
  if (edge_threshold_px < 3 || edge_threshold_px > 64) {
    ThrowInputError("features.edge_threshold_px", "must be in [3, 64]");
  }
}

std::vector<size_t> BucketKeypoints(const std::vector<cv::KeyPoint>& keypoints, int width,
                                    int height, int grid_cols, int grid_rows, size_t max_total) {
  const size_t cells = static_cast<size_t>(grid_cols) * grid_rows;
  std::vector<std::vector<size_t>> by_cell(cells);
  for (size_t i = 0; i < keypoints.size(); ++i) {
    const int col = std::clamp(static_cast<int>(keypoints[i].pt.x * grid_cols / width), 0,
                               grid_cols - 1);
    const int row = std::clamp(static_cast<int>(keypoints[i].pt.y * grid_rows / height), 0,
                               grid_rows - 1);
    by_cell[static_cast<size_t>(row) * grid_cols + col].push_back(i);
  }
  auto stronger = [&](size_t a, size_t b) {
    if (keypoints[a].response != keypoints[b].response) {
      return keypoints[a].response > keypoints[b].response;
    }
    return a < b;  // deterministic ties
  };
  for (auto& cell : by_cell) std::sort(cell.begin(), cell.end(), stronger);

  const size_t per_cell = (max_total + cells - 1) / cells;
  std::vector<size_t> kept;
  std::vector<size_t> leftovers;
  for (const auto& cell : by_cell) {
    for (size_t j = 0; j < cell.size(); ++j) {
      (j < per_cell ? kept : leftovers).push_back(cell[j]);
    }
  }
  if (kept.size() > max_total) {
    // More cells than slots: keep the strongest per-cell winners.
    std::sort(kept.begin(), kept.end(), stronger);
    kept.resize(max_total);
  } else {
    std::sort(leftovers.begin(), leftovers.end(), stronger);
    for (size_t i = 0; i < leftovers.size() && kept.size() < max_total; ++i) {
      kept.push_back(leftovers[i]);
    }
  }
  return kept;
}

CameraFeatures ExtractFeatures(const cv::Mat& image, const cv::Mat& ignore_mask,
                               const CameraModel& camera,
                               const FeatureExtractorOptions& options) {
  options.Check();
  CameraFeatures features;
  if (image.empty()) return features;
  if (image.type() != CV_8UC1) {
    ThrowInputError("image", "features need an 8-bit grayscale image");
  }
  if (!ignore_mask.empty() && ignore_mask.size() != image.size()) {
    ThrowInputError("mask", "ignore-mask size differs from the image size");
  }

  // Detection mask: 255 where features may be found.
  cv::Mat detect_mask(image.size(), CV_8UC1, cv::Scalar(255));
  if (!ignore_mask.empty()) detect_mask.setTo(0, ignore_mask != 0);

  const int candidates = options.max_features * options.candidates_factor;
  cv::Ptr<cv::ORB> orb = cv::ORB::create(candidates, static_cast<float>(options.scale_factor),
                                         options.pyramid_levels, options.edge_threshold_px, 0, 2,
                                         cv::ORB::HARRIS_SCORE, 31, options.fast_threshold);
  std::vector<cv::KeyPoint> detected;
  orb->detect(image, detected, detect_mask);
  if (static_cast<int>(detected.size()) < options.max_features && options.min_fast_threshold <
                                                                        options.fast_threshold) {
    // Low-contrast images: retry with a lower FAST threshold.
    orb->setFastThreshold(options.min_fast_threshold);
    detected.clear();
    orb->detect(image, detected, detect_mask);
  }

  // Keep only keypoints the camera model can turn into bearings.
  std::vector<cv::KeyPoint> valid;
  valid.reserve(detected.size());
  for (const cv::KeyPoint& keypoint : detected) {
    if (camera.Unproject(Eigen::Vector2d(keypoint.pt.x, keypoint.pt.y))) valid.push_back(keypoint);
  }
  const std::vector<size_t> kept =
      BucketKeypoints(valid, image.cols, image.rows, options.grid_cols, options.grid_rows,
                      static_cast<size_t>(options.max_features));
  std::vector<cv::KeyPoint> selected;
  selected.reserve(kept.size());
  for (size_t index : kept) selected.push_back(valid[index]);

  orb->compute(image, selected, features.descriptors);  // may drop border keypoints
  features.keypoints = std::move(selected);
  features.bearings.reserve(features.keypoints.size());
  for (const cv::KeyPoint& keypoint : features.keypoints) {
    features.bearings.push_back(*camera.Unproject(Eigen::Vector2d(keypoint.pt.x, keypoint.pt.y)));
  }
  return features;
}

}  // namespace mcoo
