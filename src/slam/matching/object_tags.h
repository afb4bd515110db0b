#pragma once

// Object identities of keypoints, for object-aided feature matching.
//
// The perception's tracker gives each detection a per-camera `track_id`
// that is stable over time, and `view_group` ties the detections of one
// object in several cameras at one timestamp together. ObjectTagger chains
// both into object keys (union-find over (camera, track_id), joined through
// view groups as they are seen), and tags every keypoint that lies inside
// exactly one detection's outline (else box) with its detection's key.
// Matching then prefers partners on the same object and refuses partners
// on another one (see MatchEpipolar), so repeated texture on two similar
// objects (two cars of one model) does not produce cross-object points.
//
// The keys are the semantic chain only (stage (a) of the object
// association); a tracker's identity switch splits one object into two
// keys, which only costs matches between those two tracks.

#include <array>
#include <cstdint>
#include <map>
#include <utility>
#include <vector>

#include <opencv2/core/types.hpp>

#include "slam/map/multi_frame_features.h"
#include "slam/sequence/perception.h"

namespace mcoo {

// No object (outside every detection, inside several, or in a detection
// without a track id).
constexpr int32_t kNoObjectKey = -1;

// The image region of a detection: inside its outline when it has one (a
// box also holds background behind the object), else inside its box.
class DetectionRegion {
 public:
  explicit DetectionRegion(const Detection& detection);
  bool Contains(const cv::Point2f& pixel) const;

 private:
  std::array<double, 4> bbox_;
  std::vector<cv::Point2f> outline_;  // empty: the box alone
};

class ObjectTagger {
 public:
  // Per camera, per keypoint of `features`: the object key of the
  // detection it lies in, or kNoObjectKey. Records the view groups of
  // `perception` (joins keys). Cameras missing from `perception` get all
  // kNoObjectKey.
  std::vector<std::vector<int32_t>> TagKeypoints(const FramePerception& perception,
                                                 const MultiFrameFeatures& features);

  // The current representative of a key (keys joined later through a view
  // group share one); kNoObjectKey stays kNoObjectKey.
  int32_t Resolve(int32_t key) const;
  // `keys` with every entry resolved.
  std::vector<int32_t> Resolve(const std::vector<int32_t>& keys) const;

  // Keys handed out so far.
  size_t size() const { return parent_.size(); }

 private:
  int32_t KeyOf(int camera, int64_t track_id);
  void Join(int32_t a, int32_t b);

  std::map<std::pair<int, int64_t>, int32_t> keys_;
  mutable std::vector<int32_t> parent_;
};

}  // namespace mcoo
