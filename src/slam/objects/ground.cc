#include "slam/objects/ground.h"

#include <algorithm>
#include <cmath>

#include "graph/util/error.h"

namespace mcoo::objects {

void BodyHeightOptions::Check() const {
  if (!(radius_m > 0.0) || !std::isfinite(radius_m)) {
    ThrowInputError("ground.radius_m", "must be finite and > 0");
  }
  if (!(min_height_m >= 0.0 && max_height_m > min_height_m) || !std::isfinite(max_height_m)) {
    ThrowInputError("ground.max_height_m", "must be finite and exceed min_height_m >= 0");
  }
  if (!(bin_m > 0.0) || !std::isfinite(bin_m)) ThrowInputError("ground.bin_m", "must be > 0");
  if (min_points < 1) ThrowInputError("ground.min_points", "must be at least 1");
}

std::optional<double> EstimateBodyHeight(const std::vector<Rigid3d>& world_from_body,
                                         const std::vector<Eigen::Vector3d>& points_world,
                                         const Eigen::Vector3d& body_up,
                                         const BodyHeightOptions& options) {
  options.Check();
  if (!IsUsableDirection(body_up)) {
    ThrowInputError("body_up", "must be a finite non-zero vector (length in [1e-100, 1e100])");
  }
  const Eigen::Vector3d up = body_up.normalized();
  std::vector<double> heights;
  const double radius2 = options.radius_m * options.radius_m;
  for (const Rigid3d& pose : world_from_body) {
    const Rigid3d body_from_world = pose.Inverse();
    const Eigen::Matrix3d rotation = body_from_world.rotation.toRotationMatrix();
    for (const Eigen::Vector3d& point : points_world) {
      const Eigen::Vector3d p = rotation * point + body_from_world.translation;
      const double height = -up.dot(p);
      if (!(height >= options.min_height_m && height <= options.max_height_m)) continue;
      if ((p + height * up).squaredNorm() > radius2) continue;
      heights.push_back(height);
    }
  }
  const int bins =
      static_cast<int>(std::ceil((options.max_height_m - options.min_height_m) / options.bin_m)) +
      1;
  std::vector<int> histogram(static_cast<size_t>(bins), 0);
  for (const double h : heights) {
    ++histogram[static_cast<size_t>((h - options.min_height_m) / options.bin_m)];
  }
  // The mode of the histogram smoothed over five bins.
  int best = -1;
  int best_count = 0;
  for (int b = 0; b < bins; ++b) {
    int count = 0;
    for (int k = std::max(0, b - 2); k <= std::min(bins - 1, b + 2); ++k) count += histogram[k];
    if (count > best_count) {
      best_count = count;
      best = b;
    }
  }
  if (best < 0 || best_count < options.min_points) return std::nullopt;
  const double centre = options.min_height_m + (best + 0.5) * options.bin_m;
  std::vector<double> near;
  for (const double h : heights) {
    if (std::abs(h - centre) <= 2.5 * options.bin_m) near.push_back(h);
  }
  std::nth_element(near.begin(), near.begin() + near.size() / 2, near.end());
  return near[near.size() / 2];
}

}  // namespace mcoo::objects
