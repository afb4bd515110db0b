#pragma once

#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "graph/geometry/rigid3.h"
#include "slam/camera/camera_model.h"

namespace mcoo {

// One camera of a rig: its calibrated model and where it sits on the body.
struct RigCamera {
  std::string name;                          // unique within the rig, e.g. "cam0" or "front"
  std::shared_ptr<const CameraModel> model;  // never null in a checked rig
  Rigid3d body_from_cam;                     // extrinsics: camera frame -> body frame
  std::filesystem::path mask_path;           // optional ignore-mask image (non-zero = ignore)
  std::optional<Rigid3d> cam_from_imu;       // Kalibr T_cam_imu when given
  std::string rostopic;                      // kept for round trips, unused otherwise
};

// N synchronized cameras rigidly mounted on one body. The body frame is the
// frame in which trajectories (world_from_body) are expressed.
class Rig {
 public:
  Rig() = default;
  explicit Rig(std::vector<RigCamera> cameras) : cameras_(std::move(cameras)) {}

  size_t size() const { return cameras_.size(); }
  bool empty() const { return cameras_.empty(); }
  const RigCamera& camera(size_t index) const { return cameras_.at(index); }
  const std::vector<RigCamera>& cameras() const { return cameras_; }
  std::vector<RigCamera>& mutable_cameras() { return cameras_; }
  void AddCamera(RigCamera camera) { cameras_.push_back(std::move(camera)); }

  // Which way is up in the body frame, when the rig says (rig.yaml's
  // `body_up`; the presets' z, a camera-frame body's -y as KITTI's cam0): the
  // object layer's default for its class shape priors and ground search
  // (ObjectMapperOptions::body_up). Unit length when set.
  const std::optional<Eigen::Vector3d>& body_up() const { return body_up_; }
  // Stores `up` normalized (to within 1e-12); throws InputError unless it is a usable
  // direction (IsUsableDirection). nullopt clears it.
  void set_body_up(const std::optional<Eigen::Vector3d>& up);

  // Index of the camera with this name, or a numeric index ("2"); nullopt if none.
  std::optional<size_t> FindCamera(const std::string& name_or_index) const;

  // Throws InputError naming `source` (a file name) and the camera/field when
  // the rig is empty, a model is missing, names repeat or an extrinsic is not
  // a rigid transform.
  void Check(const std::string& source) const;

 private:
  std::vector<RigCamera> cameras_;
  std::optional<Eigen::Vector3d> body_up_;
};

}  // namespace mcoo
