#pragma once

#include <optional>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "graph/geometry/rigid3.h"
#include "slam/geometry/robust_loss.h"

namespace mcoo {

// A 2D-3D match for the pose of a rig: a unit bearing in camera `camera` of
// the rig and the world point it observes.
struct BearingPointCorrespondence {
  int camera = 0;                                             // index into body_from_cam
  Eigen::Vector3d bearing_in_cam = Eigen::Vector3d::UnitZ();  // unit; any direction, z < 0 too
  Eigen::Vector3d point_in_world = Eigen::Vector3d::Zero();
};

// The minimal solver inside RANSAC (OpenGV).
enum class AbsolutePoseSolver {
  kAuto,   // kKneip when every correspondence comes from one camera, else kGp3p
  kGp3p,   // generalized P3P over all cameras of the rig (non-central)
  kKneip,  // central P3P (Kneip 2011); requires a single camera
  kGao,    // central P3P (Gao 2003); requires a single camera
};
std::string_view AbsolutePoseSolverName(AbsolutePoseSolver solver);  // "auto", "gp3p", ...

// The nonlinear refinement of a rig pose on the bearing residuals.
struct PoseRefinementOptions {
  RobustLoss loss = RobustLoss::kHuber;  // robust loss on the tangent-plane residuals
  double loss_scale_deg = 0.5;           // angular error where the loss starts to down-weight
  double max_error_deg = 1.0;            // inlier threshold on the angular error after refinement
  int rounds = 2;                        // refine, drop outliers, refine again on the inliers...
  int max_iterations = 50;               // Levenberg-Marquardt iterations per round
  int min_inliers = 6;                   // fewer inliers after refinement: no pose
  int num_threads = 1;                   // Ceres threads (1 keeps results bit-for-bit repeatable)

  // Throws InputError naming the field that is out of range.
  void Check() const;
};

struct AbsolutePoseOptions {
  AbsolutePoseSolver solver = AbsolutePoseSolver::kAuto;  // minimal solver for the hypotheses
  double ransac_max_error_deg = 1.0;  // inlier threshold (OpenGV's 1 - cos(angle) score)
  int ransac_max_iterations = 1000;   // hypotheses at most (fewer once confident)
  double ransac_confidence = 0.999;   // probability of drawing one all-inlier sample
  int min_inliers = 6;                // fewer RANSAC inliers: no pose
  bool refine = true;                 // run the Ceres refinement on the RANSAC inliers
  PoseRefinementOptions refinement;   // used when `refine`

  // Throws InputError naming the field that is out of range.
  void Check() const;
};

struct AbsolutePoseResult {
  Rigid3d world_from_body;
  std::vector<bool> inlier_mask;  // one per correspondence
  int num_inliers = 0;
  double rms_error_deg = 0.0;     // root mean square angular error over the inliers
  int ransac_iterations = 0;      // 0 for the refine-only entry point
  int refinement_iterations = 0;  // Levenberg-Marquardt iterations summed over the rounds
  bool central = false;           // a single-camera solver produced the hypothesis
};

// Generalized absolute pose (multi-camera PnP): estimates world_from_body
// from correspondences spread over all cameras of a rig with OpenGV's RANSAC
// (GP3P, or central P3P for a single camera), then refines it with Ceres on
// the inliers. Nullopt when there are too few correspondences or inliers.
// Throws InputError for invalid options, a camera index outside
// body_from_cam, or a non-finite or zero bearing.
std::optional<AbsolutePoseResult> EstimateGeneralizedAbsolutePose(
    const AbsolutePoseOptions& options, const std::vector<Rigid3d>& body_from_cam,
    const std::vector<BearingPointCorrespondence>& correspondences);

// Refines a pose prior (e.g. from a motion model in tracking) on all
// correspondences with a robust loss, dropping outliers between rounds.
// Nullopt when fewer than `min_inliers` survive. Throws as above.
std::optional<AbsolutePoseResult> RefineGeneralizedAbsolutePose(
    const PoseRefinementOptions& options, const std::vector<Rigid3d>& body_from_cam,
    const std::vector<BearingPointCorrespondence>& correspondences,
    const Rigid3d& world_from_body_prior);

}  // namespace mcoo
