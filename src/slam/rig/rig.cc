#include "slam/rig/rig.h"

#include <cmath>
#include <set>

#include "graph/util/error.h"
#include "graph/util/string_util.h"

namespace mcoo {

std::optional<size_t> Rig::FindCamera(const std::string& name_or_index) const {
  for (size_t i = 0; i < cameras_.size(); ++i) {
    if (cameras_[i].name == name_or_index) return i;
  }
  if (const std::optional<long long> index = ParseInt(name_or_index)) {
    if (*index >= 0 && static_cast<size_t>(*index) < cameras_.size()) {
      return static_cast<size_t>(*index);
    }
  }
  return std::nullopt;
}

void Rig::set_body_up(const std::optional<Eigen::Vector3d>& up) {
  if (up && !IsUsableDirection(*up)) {
    ThrowInputError("body_up", "must be a finite non-zero vector (length in [1e-100, 1e100])");
  }
  if (!up) {
    body_up_.reset();
    return;
  }
  // Normalized unless it already is (to rounding): a written rig reads back
  // bit-exactly.
  const double length = up->norm();
  body_up_ = std::abs(length - 1.0) <= 1e-12 ? *up : Eigen::Vector3d(*up / length);
}

void Rig::Check(const std::string& source) const {
  if (cameras_.empty()) ThrowInputError(source, "the rig has no cameras");
  std::set<std::string> names;
  for (size_t i = 0; i < cameras_.size(); ++i) {
    const RigCamera& camera = cameras_[i];
    const std::string where =
        "camera " + std::to_string(i) + (camera.name.empty() ? "" : " ('" + camera.name + "')");
    if (camera.name.empty()) ThrowInputError(source, where + ": name is empty");
    if (!names.insert(camera.name).second) {
      ThrowInputError(source, where + ": duplicate camera name '" + camera.name + "'");
    }
    if (camera.model == nullptr) ThrowInputError(source, where + ": no camera model");
    std::string error;
    if (!Rigid3dFromMatrix(camera.body_from_cam.ToMatrix(), &error)) {
      ThrowInputError(source, where + ": body_from_cam: " + error);
    }
  }
}

}  // namespace mcoo
