#pragma once

#include <vector>

#include "slam/features/feature_extractor.h"

namespace mcoo {

// The features of one synchronized multi-frame: one CameraFeatures per camera
// of the rig, in rig order.
struct MultiFrameFeatures {
  std::vector<CameraFeatures> cameras;

  size_t num_cameras() const { return cameras.size(); }
  // Keypoints summed over all cameras.
  size_t num_keypoints() const {
    size_t total = 0;
    for (const CameraFeatures& features : cameras) total += features.size();
    return total;
  }
};

}  // namespace mcoo
