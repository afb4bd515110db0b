#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "slam/synthetic/shapes.h"

namespace mcoo::synthetic {

// An object class of the synthetic street, with the labels a detector tends
// to confuse it with (used to inject label errors).
struct ObjectClass {
  std::string name;                  // the label, as an open-vocabulary detector would say it
  std::vector<std::string> similar;  // plausible wrong labels
};

// All classes: car, truck, bus, bicycle, motorcycle, tree, bench, fire
// hydrant, traffic cone, trash bin, street lamp, traffic sign, mailbox,
// bollard, potted plant.
const std::vector<ObjectClass>& ObjectClasses();
// The class of that name, or null.
const ObjectClass* FindObjectClass(std::string_view name);

// One object instance as parts in its own frame: x forward (length), y left,
// z up, origin on the ground below the centre of its footprint. The parts'
// `world_from_local` and `center` are relative to that frame.
struct ObjectModel {
  std::string class_name;
  std::vector<Primitive> parts;
  Eigen::Vector3f box_min;  // tight box of all parts, object frame
  Eigen::Vector3f box_max;
};

// Builds an instance of `class_name` whose size, proportions, colours and
// variant (e.g. conifer or broadleaf tree, round or wheelie bin) are drawn
// from `seed`. Throws std::invalid_argument for an unknown class.
ObjectModel BuildObjectModel(std::string_view class_name, uint64_t seed);

}  // namespace mcoo::synthetic
