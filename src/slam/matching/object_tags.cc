#include "slam/matching/object_tags.h"

#include <opencv2/imgproc.hpp>

namespace mcoo {

DetectionRegion::DetectionRegion(const Detection& detection) : bbox_(detection.bbox) {
  if (detection.contour.size() < 3) return;
  outline_.reserve(detection.contour.size());
  for (const Eigen::Vector2d& p : detection.contour) {
    outline_.emplace_back(static_cast<float>(p.x()), static_cast<float>(p.y()));
  }
}

bool DetectionRegion::Contains(const cv::Point2f& pixel) const {
  if (pixel.x < bbox_[0] || pixel.x > bbox_[2] || pixel.y < bbox_[1] || pixel.y > bbox_[3]) {
    return false;
  }
  return outline_.empty() || cv::pointPolygonTest(outline_, pixel, false) >= 0;
}

int32_t ObjectTagger::KeyOf(int camera, int64_t track_id) {
  const auto [it, inserted] =
      keys_.emplace(std::make_pair(camera, track_id), static_cast<int32_t>(parent_.size()));
  if (inserted) parent_.push_back(it->second);
  return it->second;
}

int32_t ObjectTagger::Resolve(int32_t key) const {
  if (key < 0) return kNoObjectKey;
  int32_t root = key;
  while (parent_[static_cast<size_t>(root)] != root) root = parent_[static_cast<size_t>(root)];
  // Path compression.
  while (parent_[static_cast<size_t>(key)] != root) {
    const int32_t next = parent_[static_cast<size_t>(key)];
    parent_[static_cast<size_t>(key)] = root;
    key = next;
  }
  return root;
}

std::vector<int32_t> ObjectTagger::Resolve(const std::vector<int32_t>& keys) const {
  std::vector<int32_t> resolved(keys.size());
  for (size_t i = 0; i < keys.size(); ++i) resolved[i] = Resolve(keys[i]);
  return resolved;
}

void ObjectTagger::Join(int32_t a, int32_t b) {
  a = Resolve(a);
  b = Resolve(b);
  if (a == b) return;
  // The older key stays the representative.
  if (b < a) std::swap(a, b);
  parent_[static_cast<size_t>(b)] = a;
}

std::vector<std::vector<int32_t>> ObjectTagger::TagKeypoints(const FramePerception& perception,
                                                             const MultiFrameFeatures& features) {
  std::vector<std::vector<int32_t>> tags(features.num_cameras());
  std::map<int64_t, int32_t> groups;  // view_group -> key at this timestamp
  for (size_t c = 0; c < features.num_cameras(); ++c) {
    const CameraFeatures& camera_features = features.cameras[c];
    tags[c].assign(camera_features.size(), kNoObjectKey);
    const CameraPerception* camera = perception.FindCamera(static_cast<int>(c));
    if (camera == nullptr) continue;
    // Keypoints claimed by detections of two different keys stay untagged
    // (occlusion boundaries: which object the corner is on is unknown).
    std::vector<bool> contested(camera_features.size(), false);
    for (const Detection& detection : camera->detections) {
      if (!detection.track_id) continue;
      const int32_t key = KeyOf(static_cast<int>(c), *detection.track_id);
      if (detection.view_group) {
        const auto [group, inserted] = groups.emplace(*detection.view_group, key);
        if (!inserted) Join(group->second, key);
      }
      const DetectionRegion region(detection);
      for (size_t k = 0; k < camera_features.size(); ++k) {
        if (!region.Contains(camera_features.keypoints[k].pt)) continue;
        int32_t& tag = tags[c][k];
        if (tag == kNoObjectKey && !contested[k]) {
          tag = key;
        } else if (tag != key) {
          tag = kNoObjectKey;
          contested[k] = true;
        }
      }
    }
  }
  return tags;
}

}  // namespace mcoo
