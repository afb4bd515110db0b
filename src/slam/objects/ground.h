#pragma once

#include <optional>
#include <vector>

#include <Eigen/Core>

#include "graph/geometry/rigid3.h"

namespace mcoo::objects {

// Where the ground is, from the map: a vehicle drives on it, so the map
// points of the road around each keyframe lie at one height below the body.

struct BodyHeightOptions {
  double radius_m = 10.0;     // points within this horizontal distance of a keyframe
  double min_height_m = 0.2;  // ... and this far below its body origin
  double max_height_m = 5.0;  // ... but no farther
  double bin_m = 0.05;        // histogram resolution
  int min_points = 30;        // fewest points within +-2 bins of the mode

  // Throws InputError naming the field that is out of range.
  void Check() const;
};

// The height of the body frame's origin above the ground: the mode of the
// heights below the body origin (along `body_up`, in the body frame) of the
// points around every keyframe, refined as the median within two bins of
// it. nullopt when too few points are below the keyframes.
std::optional<double> EstimateBodyHeight(const std::vector<Rigid3d>& world_from_body,
                                         const std::vector<Eigen::Vector3d>& points_world,
                                         const Eigen::Vector3d& body_up,
                                         const BodyHeightOptions& options = {});

}  // namespace mcoo::objects
