#include "slam/geometry/absolute_pose.h"

#include <cmath>
#include <memory>
#include <string>

#include <ceres/manifold.h>
#include <ceres/problem.h>
#include <ceres/solver.h>
#include <opengv/absolute_pose/CentralAbsoluteAdapter.hpp>
#include <opengv/absolute_pose/NoncentralAbsoluteAdapter.hpp>
#include <opengv/sac/Ransac.hpp>
#include <opengv/sac_problems/absolute_pose/AbsolutePoseSacProblem.hpp>

#include "graph/util/error.h"
#include "slam/geometry/bearing_residual.h"
#include "slam/geometry/ceres_costs.h"

namespace mcoo {

namespace {

constexpr double kRadiansPerDegree = 3.14159265358979323846 / 180.0;

using SacProblem = opengv::sac_problems::absolute_pose::AbsolutePoseSacProblem;

// Checks the inputs and returns the correspondences with unit bearings.
std::vector<BearingPointCorrespondence> CheckedCorrespondences(
    const std::vector<Rigid3d>& body_from_cam,
    const std::vector<BearingPointCorrespondence>& correspondences) {
  std::vector<BearingPointCorrespondence> checked = correspondences;
  for (size_t index = 0; index < checked.size(); ++index) {
    BearingPointCorrespondence& correspondence = checked[index];
    const std::string name = "correspondences[" + std::to_string(index) + "]";
    if (correspondence.camera < 0 ||
        correspondence.camera >= static_cast<int>(body_from_cam.size())) {
      ThrowInputError(name + ".camera", "must index body_from_cam (" +
                                            std::to_string(body_from_cam.size()) + " cameras)");
    }
    const double norm = correspondence.bearing_in_cam.norm();
    if (!std::isfinite(norm) || norm < 1e-12) {
      ThrowInputError(name + ".bearing_in_cam", "must be a finite non-zero vector");
    }
    if (!correspondence.point_in_world.allFinite()) {
      ThrowInputError(name + ".point_in_world", "must be finite");
    }
    correspondence.bearing_in_cam /= norm;
  }
  return checked;
}

double ErrorDeg(const BearingPointCorrespondence& correspondence,
                const std::vector<Rigid3d>& cam_from_body, const Rigid3d& body_from_world) {
  const Eigen::Vector3d point_in_cam =
      cam_from_body[correspondence.camera] * (body_from_world * correspondence.point_in_world);
  if (!(point_in_cam.norm() > 0.0)) return 180.0;
  return AngleDeg(correspondence.bearing_in_cam, point_in_cam);
}

// Marks inliers of `world_from_body` and returns their count; the RMS error
// over them goes to `rms_error_deg`.
int MarkInliers(const std::vector<BearingPointCorrespondence>& correspondences,
                const std::vector<Rigid3d>& cam_from_body, const Rigid3d& world_from_body,
                double max_error_deg, std::vector<bool>* mask, double* rms_error_deg) {
  const Rigid3d body_from_world = world_from_body.Inverse();
  mask->assign(correspondences.size(), false);
  int count = 0;
  double squared_sum = 0.0;
  for (size_t index = 0; index < correspondences.size(); ++index) {
    const double error = ErrorDeg(correspondences[index], cam_from_body, body_from_world);
    if (error <= max_error_deg) {
      (*mask)[index] = true;
      ++count;
      squared_sum += error * error;
    }
  }
  *rms_error_deg = count > 0 ? std::sqrt(squared_sum / count) : 0.0;
  return count;
}

// One Levenberg-Marquardt solve of the pose on the active correspondences.
// Returns the number of iterations.
int SolvePose(const PoseRefinementOptions& options, const std::vector<Rigid3d>& body_from_cam,
              const std::vector<BearingPointCorrespondence>& correspondences,
              const std::vector<bool>& active, Rigid3d* world_from_body) {
  int active_count = 0;
  for (bool flag : active) active_count += flag ? 1 : 0;
  if (active_count == 0) return 0;
  Eigen::Quaterniond rotation = world_from_body->rotation.normalized();
  Eigen::Vector3d translation = world_from_body->translation;
  ceres::Problem problem;  // owns the costs, the loss and the manifold
  ceres::LossFunction* loss =
      geometry_internal::CreateLoss(options.loss, options.loss_scale_deg * kRadiansPerDegree)
          .release();
  for (size_t index = 0; index < correspondences.size(); ++index) {
    if (!active[index]) continue;
    const BearingPointCorrespondence& correspondence = correspondences[index];
    problem.AddResidualBlock(
        new geometry_internal::RigPoseBearingCost(correspondence.bearing_in_cam,
                                                  body_from_cam[correspondence.camera],
                                                  correspondence.point_in_world),
        loss, rotation.coeffs().data(), translation.data());
  }
  problem.SetManifold(rotation.coeffs().data(), new ceres::EigenQuaternionManifold);

  ceres::Solver::Options solver_options;
  solver_options.linear_solver_type = ceres::DENSE_QR;
  solver_options.max_num_iterations = options.max_iterations;
  solver_options.num_threads = options.num_threads;
  solver_options.function_tolerance = 1e-10;
  solver_options.gradient_tolerance = 1e-14;
  solver_options.parameter_tolerance = 1e-10;
  solver_options.logging_type = ceres::SILENT;
  solver_options.minimizer_progress_to_stdout = false;
  ceres::Solver::Summary summary;
  ceres::Solve(solver_options, &problem, &summary);
  if (summary.IsSolutionUsable()) {
    *world_from_body = Rigid3d(rotation, translation);
  }
  return static_cast<int>(summary.iterations.size()) - 1;
}

std::optional<AbsolutePoseResult> RefineRounds(
    const PoseRefinementOptions& options, const std::vector<Rigid3d>& body_from_cam,
    const std::vector<BearingPointCorrespondence>& correspondences, const Rigid3d& initial,
    std::vector<bool> active) {
  std::vector<Rigid3d> cam_from_body;
  for (const Rigid3d& extrinsics : body_from_cam) cam_from_body.push_back(extrinsics.Inverse());
  AbsolutePoseResult result;
  result.world_from_body = initial;
  for (int round = 0; round < options.rounds; ++round) {
    int active_count = 0;
    for (bool flag : active) active_count += flag ? 1 : 0;
    if (active_count < options.min_inliers) return std::nullopt;
    result.refinement_iterations +=
        SolvePose(options, body_from_cam, correspondences, active, &result.world_from_body);
    double unused_rms = 0.0;
    MarkInliers(correspondences, cam_from_body, result.world_from_body, options.max_error_deg,
                &active, &unused_rms);
  }
  result.num_inliers =
      MarkInliers(correspondences, cam_from_body, result.world_from_body, options.max_error_deg,
                  &result.inlier_mask, &result.rms_error_deg);
  if (result.num_inliers < options.min_inliers) return std::nullopt;
  return result;
}

// Runs OpenGV's RANSAC; returns world_from_body and the inlier indices.
bool RunRansac(const AbsolutePoseOptions& options, bool central,
               const std::vector<Rigid3d>& body_from_cam,
               const std::vector<BearingPointCorrespondence>& correspondences,
               Rigid3d* world_from_body, std::vector<int>* inliers, int* iterations) {
  opengv::bearingVectors_t bearings;
  opengv::points_t points;
  std::vector<int> cameras;
  for (const BearingPointCorrespondence& correspondence : correspondences) {
    bearings.push_back(correspondence.bearing_in_cam);
    points.push_back(correspondence.point_in_world);
    cameras.push_back(correspondence.camera);
  }
  opengv::translations_t offsets;
  opengv::rotations_t rotations;
  for (const Rigid3d& extrinsics : body_from_cam) {
    offsets.push_back(extrinsics.translation);
    rotations.push_back(extrinsics.rotation.toRotationMatrix());
  }

  SacProblem::Algorithm algorithm = SacProblem::GP3P;
  if (central) {
    algorithm = options.solver == AbsolutePoseSolver::kGao ? SacProblem::GAO : SacProblem::KNEIP;
  }
  // The adapters keep references to the vectors above.
  std::unique_ptr<opengv::absolute_pose::AbsoluteAdapterBase> adapter;
  if (central) {
    adapter = std::make_unique<opengv::absolute_pose::CentralAbsoluteAdapter>(bearings, points);
  } else {
    adapter = std::make_unique<opengv::absolute_pose::NoncentralAbsoluteAdapter>(
        bearings, cameras, points, offsets, rotations);
  }
  opengv::sac::Ransac<SacProblem> ransac;
  // A fixed seed (randomSeed = false) keeps the estimate repeatable.
  ransac.sac_model_ = std::make_shared<SacProblem>(*adapter, algorithm, /*randomSeed=*/false);
  ransac.threshold_ = 1.0 - std::cos(options.ransac_max_error_deg * kRadiansPerDegree);
  ransac.max_iterations_ = options.ransac_max_iterations;
  ransac.probability_ = options.ransac_confidence;
  if (!ransac.computeModel(0)) return false;
  *iterations = ransac.iterations_;
  const opengv::transformation_t& model = ransac.model_coefficients_;
  if (!model.allFinite()) return false;
  Rigid3d pose(Eigen::Quaterniond(model.leftCols<3>()), model.col(3));
  if (central) {
    // The central solvers see a single camera: the model is world_from_cam.
    pose = pose * body_from_cam[correspondences.front().camera].Inverse();
  }
  *world_from_body = pose;
  *inliers = ransac.inliers_;
  return true;
}

}  // namespace

std::string_view AbsolutePoseSolverName(AbsolutePoseSolver solver) {
  switch (solver) {
    case AbsolutePoseSolver::kAuto:
      return "auto";
    case AbsolutePoseSolver::kGp3p:
      return "gp3p";
    case AbsolutePoseSolver::kKneip:
      return "kneip";
    case AbsolutePoseSolver::kGao:
      return "gao";
  }
  return "auto";
}

void PoseRefinementOptions::Check() const {
  if (!(loss_scale_deg > 0.0 && loss_scale_deg <= 90.0)) {
    ThrowInputError("loss_scale_deg", "must be in (0, 90]");
  }
  if (!(max_error_deg > 0.0 && max_error_deg <= 90.0)) {
    ThrowInputError("max_error_deg", "must be in (0, 90]");
  }
  if (rounds < 1 || rounds > 10) ThrowInputError("rounds", "must be in [1, 10]");
  if (max_iterations < 1 || max_iterations > 1000) {
    ThrowInputError("max_iterations", "must be in [1, 1000]");
  }
  if (min_inliers < 3) ThrowInputError("min_inliers", "must be at least 3");
  if (num_threads < 1 || num_threads > 256) ThrowInputError("num_threads", "must be in [1, 256]");
}

void AbsolutePoseOptions::Check() const {
  if (!(ransac_max_error_deg > 0.0 && ransac_max_error_deg <= 90.0)) {
    ThrowInputError("ransac_max_error_deg", "must be in (0, 90]");
  }
  if (ransac_max_iterations < 1 || ransac_max_iterations > 1000000) {
    ThrowInputError("ransac_max_iterations", "must be in [1, 1000000]");
  }
  if (!(ransac_confidence > 0.0 && ransac_confidence < 1.0)) {
    ThrowInputError("ransac_confidence", "must be in (0, 1)");
  }
  if (min_inliers < 4) ThrowInputError("min_inliers", "must be at least 4");
  if (refine) refinement.Check();
}

std::optional<AbsolutePoseResult> EstimateGeneralizedAbsolutePose(
    const AbsolutePoseOptions& options, const std::vector<Rigid3d>& body_from_cam,
    const std::vector<BearingPointCorrespondence>& correspondences) {
  options.Check();
  const std::vector<BearingPointCorrespondence> checked =
      CheckedCorrespondences(body_from_cam, correspondences);
  bool single_camera = true;
  for (const BearingPointCorrespondence& correspondence : checked) {
    single_camera = single_camera && correspondence.camera == checked.front().camera;
  }
  const bool central = options.solver == AbsolutePoseSolver::kAuto
                           ? single_camera
                           : options.solver != AbsolutePoseSolver::kGp3p;
  if (central && !single_camera) {
    ThrowInputError("solver", std::string(AbsolutePoseSolverName(options.solver)) +
                                  " is central and needs correspondences from a single camera");
  }
  // Every solver samples 4 correspondences (3 + 1 to pick among solutions).
  if (checked.size() < 4 || static_cast<int>(checked.size()) < options.min_inliers) {
    return std::nullopt;
  }

  Rigid3d world_from_body;
  std::vector<int> inliers;
  int iterations = 0;
  if (!RunRansac(options, central, body_from_cam, checked, &world_from_body, &inliers,
                 &iterations)) {
    return std::nullopt;
  }
  if (static_cast<int>(inliers.size()) < options.min_inliers) return std::nullopt;
  std::vector<bool> mask(checked.size(), false);
  for (int index : inliers) mask[index] = true;

  std::optional<AbsolutePoseResult> result;
  if (options.refine) {
    result = RefineRounds(options.refinement, body_from_cam, checked, world_from_body, mask);
  } else {
    std::vector<Rigid3d> cam_from_body;
    for (const Rigid3d& extrinsics : body_from_cam) cam_from_body.push_back(extrinsics.Inverse());
    result.emplace();
    result->world_from_body = world_from_body;
    result->num_inliers =
        MarkInliers(checked, cam_from_body, world_from_body, options.ransac_max_error_deg,
                    &result->inlier_mask, &result->rms_error_deg);
  }
  if (!result) return std::nullopt;
  result->ransac_iterations = iterations;
  result->central = central;
  return result;
}

std::optional<AbsolutePoseResult> RefineGeneralizedAbsolutePose(
    const PoseRefinementOptions& options, const std::vector<Rigid3d>& body_from_cam,
    const std::vector<BearingPointCorrespondence>& correspondences,
    const Rigid3d& world_from_body_prior) {
  options.Check();
  const std::vector<BearingPointCorrespondence> checked =
      CheckedCorrespondences(body_from_cam, correspondences);
  return RefineRounds(options, body_from_cam, checked, world_from_body_prior,
                      std::vector<bool>(checked.size(), true));
}

}  // namespace mcoo
