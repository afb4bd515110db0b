#pragma once

#include <vector>

#include <Eigen/Core>
#include <opencv2/core/mat.hpp>
#include <opencv2/core/types.hpp>

#include "slam/camera/camera_model.h"

namespace mcoo {

// Options of the per-camera ORB front end.
struct FeatureExtractorOptions {
  int max_features = 1000;       // keypoints kept per camera image
  int grid_cols = 8;             // bucketing grid: columns over the image
  int grid_rows = 6;             // bucketing grid: rows over the image
  int candidates_factor = 10;    // detect this many times max_features before bucketing
  int pyramid_levels = 8;        // ORB scale pyramid levels
  double scale_factor = 1.2;     // ORB pyramid scale step
  int fast_threshold = 20;       // FAST corner threshold (grey levels)
  int min_fast_threshold = 7;    // retried in cells where the main threshold finds little
  int edge_threshold_px = 19;    // ORB border (patch size) in pixels

  // Throws InputError naming the field that is out of range.
  void Check() const;
};

// Features of one camera image: keypoints, ORB descriptors (one CV_8U row of
// 32 bytes each) and the unit bearing of every keypoint in the camera frame.
struct CameraFeatures {
  std::vector<cv::KeyPoint> keypoints;
  cv::Mat descriptors;
  std::vector<Eigen::Vector3d> bearings;

  size_t size() const { return keypoints.size(); }
};

// Detects ORB features spread over a grid (each cell keeps its strongest
// corners, so texture-rich regions do not starve the rest), skipping pixels
// where `ignore_mask` is non-zero (empty mask = use all) and pixels the camera
// model cannot unproject (outside a fisheye's image circle). Thread-safe.
CameraFeatures ExtractFeatures(const cv::Mat& image, const cv::Mat& ignore_mask,
                               const CameraModel& camera,
                               const FeatureExtractorOptions& options = {});

// Keeps at most `max_total` keypoints, at most ceil(max_total / cells) per
// grid cell first, then fills remaining slots by response. Returns the
// indices kept, strongest first within each cell. Exposed for tests.
std::vector<size_t> BucketKeypoints(const std::vector<cv::KeyPoint>& keypoints, int width,
                                    int height, int grid_cols, int grid_rows, size_t max_total);

}  // namespace mcoo
