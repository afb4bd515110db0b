#pragma once

#include <optional>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "graph/geometry/rigid3.h"
#include "slam/geometry/robust_loss.h"

namespace mcoo {

// A 2D-2D match between two multi-frames: the same scene point seen as a
// unit bearing in camera `camera1` of the first multi-frame and in camera
// `camera2` of the second. Without overlap between cameras the two indices
// are equal; the central estimator ignores them.
struct RelativeCorrespondence {
  int camera1 = 0;  // index into body_from_cam, first multi-frame
  int camera2 = 0;  // index into body_from_cam, second multi-frame
  Eigen::Vector3d bearing1_in_cam = Eigen::Vector3d::UnitZ();  // unit; any direction
  Eigen::Vector3d bearing2_in_cam = Eigen::Vector3d::UnitZ();
};

// Minimal solvers of OpenGV's non-central relative pose RANSAC.
enum class GeneralizedRelativeSolver {
  kEigensolver,     // Kneip's generalized eigensolver (6 points): fast, local, from the prior
  kSixPoint,        // Stewenius' 6-point solver (+3): global but slow (~10 ms a sample)
  kSeventeenPoint,  // Li's linear 17-point solver: large samples, many iterations under outliers
};
// Minimal solvers of OpenGV's central relative pose RANSAC (essential matrix on bearings).
enum class CentralRelativeSolver {
  kStewenius,   // 5-point (+3 to disambiguate)
  kNister,      // 5-point (+3 to disambiguate)
  kSevenPoint,  // 7-point (+2)
  kEightPoint,  // 8-point (+1)
};
std::string_view GeneralizedRelativeSolverName(GeneralizedRelativeSolver solver);
std::string_view CentralRelativeSolverName(CentralRelativeSolver solver);

struct RelativePoseOptions {
  GeneralizedRelativeSolver generalized_solver = GeneralizedRelativeSolver::kEigensolver;  // rigs
  CentralRelativeSolver central_solver = CentralRelativeSolver::kStewenius;  // one camera
  double ransac_max_error_deg = 1.0;  // per-ray inlier angle (score 2 * (1 - cos) over both rays)
  int ransac_max_iterations = 500;    // hypotheses at most (fewer once confident)
  double ransac_confidence = 0.999;   // probability of drawing one all-inlier sample
  int min_inliers = 15;               // fewer inliers: no pose
  bool refine = true;                 // two-view bundle adjustment on the inliers (Ceres)
  RobustLoss loss = RobustLoss::kHuber;  // loss of the refinement
  double loss_scale_deg = 0.5;           // angular error where the loss starts to down-weight
  int max_iterations = 50;               // Levenberg-Marquardt iterations of the refinement
  double max_error_deg = 1.0;            // final per-ray inlier angle, after refinement
  int num_threads = 1;                   // Ceres threads (1 keeps results repeatable)

  // Throws InputError naming the field that is out of range.
  void Check() const;
};

struct RelativePoseResult {
  // The second frame in the first: body1_from_body2 (metric) for the
  // generalized estimator, cam1_from_cam2 with a unit translation (scale is
  // not observable) for the central one.
  Rigid3d first_from_second;
  std::vector<bool> inlier_mask;  // one per correspondence
  int num_inliers = 0;
  double rms_error_deg = 0.0;  // over inliers: the larger ray error at the triangulated point
  int ransac_iterations = 0;
  int refinement_iterations = 0;
};

// Relative pose between two multi-frames of a rig from bearing matches,
// also without overlap between cameras: OpenGV's non-central RANSAC, then a
// two-view bundle adjustment on the inliers. A non-central rig observes the
// metric scale when the motion rotates (a pure translation leaves it
// ambiguous). `rotation_prior` (body1_from_body2) seeds the eigensolver;
// identity when absent, which suits consecutive frames.
// Nullopt when there are too few correspondences or inliers. Throws
// InputError for invalid options, camera indices or bearings.
std::optional<RelativePoseResult> EstimateGeneralizedRelativePose(
    const RelativePoseOptions& options, const std::vector<Rigid3d>& body_from_cam,
    const std::vector<RelativeCorrespondence>& correspondences,
    const std::optional<Eigen::Quaterniond>& rotation_prior = std::nullopt);

// Relative pose of one camera (cam1_from_cam2, unit translation) from bearing
// matches with OpenGV's central RANSAC on the essential matrix, which unlike
// cv::findEssentialMat accepts bearings in every direction (z <= 0 too),
// then refined with the translation kept on the unit sphere.
std::optional<RelativePoseResult> EstimateCentralRelativePose(
    const RelativePoseOptions& options, const std::vector<RelativeCorrespondence>& correspondences);

// Relative pose of one camera (cam1_from_cam2, unit translation) through a
// plane-induced homography: cv::findHomography (RANSAC) on the normalized
// plane of the bearings in front of both views (z >= 0.2, i.e. within ~78
// degrees of the optical axis), cv::decomposeHomographyMat, the solution that
// puts the most matches in front of both views with a small error, then the
// same refinement as the essential estimator on all matches. The model for
// planar scenes (a road, a wall) and small parallax, where the essential
// matrix is ill-conditioned. Nullopt for too few matches or a pure rotation.
std::optional<RelativePoseResult> EstimateCentralHomographyPose(
    const RelativePoseOptions& options, const std::vector<RelativeCorrespondence>& correspondences);

enum class TwoViewModel { kEssential, kHomography };
std::string_view TwoViewModelName(TwoViewModel model);

struct CentralTwoViewResult {
  RelativePoseResult pose;
  TwoViewModel model = TwoViewModel::kEssential;
  // S_H / (S_H + S_E): the homography's share of the two models' scores.
  double homography_ratio = 0.0;
};

// Monocular two-view initialization with model selection (Mur-Artal et al.,
// ORB-SLAM, 2015): both models are estimated and scored on the matches in
// front of both views, S_M = sum over both transfer directions of
// max(0, 5.99 - e^2 / sigma^2) for errors under the model's chi-square bound
// (homography: 5.99, transfer angle; essential: 3.84, angle to the epipolar
// plane), with sigma = ransac_max_error_deg / sqrt(5.99). The homography is
// chosen when S_H / (S_H + S_E) > `homography_ratio_threshold`; when the
// chosen model yields no pose the other is tried.
std::optional<CentralTwoViewResult> EstimateCentralTwoViewPose(
    const RelativePoseOptions& options, const std::vector<RelativeCorrespondence>& correspondences,
    double homography_ratio_threshold = 0.45);

}  // namespace mcoo
