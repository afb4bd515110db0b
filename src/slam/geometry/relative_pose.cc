#include "slam/geometry/relative_pose.h"

#include <algorithm>
#include <cmath>
#include <memory>
#include <string>

#include <ceres/manifold.h>
#include <ceres/ordered_groups.h>
#include <ceres/problem.h>
#include <ceres/solver.h>
#include <ceres/sphere_manifold.h>
#include <opengv/relative_pose/CentralRelativeAdapter.hpp>
#include <opengv/relative_pose/NoncentralRelativeAdapter.hpp>
#include <opengv/sac/Ransac.hpp>
#include <opengv/sac_problems/relative_pose/CentralRelativePoseSacProblem.hpp>
#include <opengv/sac_problems/relative_pose/NoncentralRelativePoseSacProblem.hpp>

#include "graph/util/error.h"
#include "slam/geometry/bearing_residual.h"
#include "slam/geometry/ceres_costs.h"
#include "slam/geometry/triangulation.h"

namespace mcoo {

namespace {

constexpr double kRadiansPerDegree = 3.14159265358979323846 / 180.0;

using NoncentralProblem = opengv::sac_problems::relative_pose::NoncentralRelativePoseSacProblem;
using CentralProblem = opengv::sac_problems::relative_pose::CentralRelativePoseSacProblem;

// Checks the inputs and returns the correspondences with unit bearings. With
// `cameras` == 0 the camera indices are ignored (and set to 0).
std::vector<RelativeCorrespondence> CheckedCorrespondences(
    const std::vector<RelativeCorrespondence>& correspondences, size_t cameras) {
  std::vector<RelativeCorrespondence> checked = correspondences;
  for (size_t index = 0; index < checked.size(); ++index) {
    RelativeCorrespondence& correspondence = checked[index];
    const std::string name = "correspondences[" + std::to_string(index) + "]";
    if (cameras == 0) {
      correspondence.camera1 = 0;
      correspondence.camera2 = 0;
    }
    for (int camera : {correspondence.camera1, correspondence.camera2}) {
      if (cameras > 0 && (camera < 0 || camera >= static_cast<int>(cameras))) {
        ThrowInputError(name + ".camera",
                        "must index body_from_cam (" + std::to_string(cameras) + " cameras)");
      }
    }
    for (Eigen::Vector3d* bearing :
         {&correspondence.bearing1_in_cam, &correspondence.bearing2_in_cam}) {
      const double norm = bearing->norm();
      if (!std::isfinite(norm) || norm < 1e-12) {
        ThrowInputError(name + ".bearing", "must be a finite non-zero vector");
      }
      *bearing /= norm;
    }
  }
  return checked;
}

std::vector<BearingRay> RaysOf(const std::vector<Rigid3d>& body_from_cam,
                               const RelativeCorrespondence& correspondence,
                               const Rigid3d& first_from_second) {
  return {BearingRay{Rigid3d::Identity(), body_from_cam[correspondence.camera1],
                     correspondence.bearing1_in_cam},
          BearingRay{first_from_second, body_from_cam[correspondence.camera2],
                     correspondence.bearing2_in_cam}};
}

// The larger angular error of the two rays at their triangulated point (in
// the first frame, written to `point` when the rays meet in front of both).
// Rays meeting behind a camera score 180 degrees; parallel rays score half
// the angle between them (their point is at infinity).
double CorrespondenceErrorDeg(const std::vector<Rigid3d>& body_from_cam,
                              const RelativeCorrespondence& correspondence,
                              const Rigid3d& first_from_second,
                              std::optional<Eigen::Vector3d>* point) {
  TriangulationOptions options;
  options.min_parallax_deg = 0.0;
  options.max_error_deg = 90.0;
  options.max_iterations = 5;
  const std::vector<BearingRay> rays = RaysOf(body_from_cam, correspondence, first_from_second);
  TriangulationFailure failure = TriangulationFailure::kNone;
  const std::optional<TriangulatedPoint> triangulated =
      TriangulateBearings(options, rays, &failure);
  point->reset();
  if (triangulated) {
    *point = triangulated->point_in_world;
    return triangulated->max_error_deg;
  }
  if (failure == TriangulationFailure::kDegenerate ||
      failure == TriangulationFailure::kLowParallax) {
    const Eigen::Vector3d direction1 =
        body_from_cam[correspondence.camera1].rotation * correspondence.bearing1_in_cam;
    const Eigen::Vector3d direction2 =
        first_from_second.rotation *
        (body_from_cam[correspondence.camera2].rotation * correspondence.bearing2_in_cam);
    return 0.5 * AngleDeg(direction1, direction2);
  }
  return 180.0;
}

int MarkInliers(const std::vector<Rigid3d>& body_from_cam,
                const std::vector<RelativeCorrespondence>& correspondences,
                const Rigid3d& first_from_second, double max_error_deg, RelativePoseResult* result,
                std::vector<std::optional<Eigen::Vector3d>>* points) {
  result->inlier_mask.assign(correspondences.size(), false);
  points->assign(correspondences.size(), std::nullopt);
  int count = 0;
  double squared_sum = 0.0;
  for (size_t index = 0; index < correspondences.size(); ++index) {
    const double error = CorrespondenceErrorDeg(body_from_cam, correspondences[index],
                                                first_from_second, &(*points)[index]);
    if (error <= max_error_deg) {
      result->inlier_mask[index] = true;
      ++count;
      squared_sum += error * error;
    }
  }
  result->num_inliers = count;
  result->rms_error_deg = count > 0 ? std::sqrt(squared_sum / count) : 0.0;
  return count;
}

// Two-view bundle adjustment: the first frame fixed at the origin, the
// second frame and the points of the inliers free. With `unit_translation`
// (central case) the translation stays on the unit sphere. Returns the
// iterations, and -1 when too few points could be triangulated.
int RefineTwoView(const RelativePoseOptions& options, const std::vector<Rigid3d>& body_from_cam,
                  const std::vector<RelativeCorrespondence>& correspondences,
                  const std::vector<bool>& inlier_mask,
                  const std::vector<std::optional<Eigen::Vector3d>>& initial_points,
                  bool unit_translation, Rigid3d* first_from_second) {
  const double baseline = std::max(1.0, first_from_second->translation.norm());
  std::vector<Eigen::Vector3d> points;
  std::vector<size_t> point_correspondence;
  for (size_t index = 0; index < correspondences.size(); ++index) {
    if (!inlier_mask[index]) continue;
    if (initial_points[index]) {
      points.push_back(*initial_points[index]);
    } else {
      // Parallel rays: start far along the first ray, where they meet.
      const RelativeCorrespondence& correspondence = correspondences[index];
      const Rigid3d& extrinsics = body_from_cam[correspondence.camera1];
      points.push_back(extrinsics * (1e3 * baseline * correspondence.bearing1_in_cam));
    }
    point_correspondence.push_back(index);
  }
  if (points.size() < 6) return -1;

  Eigen::Quaterniond first_rotation = Eigen::Quaterniond::Identity();
  Eigen::Vector3d first_translation = Eigen::Vector3d::Zero();
  Eigen::Quaterniond second_rotation = first_from_second->rotation.normalized();
  Eigen::Vector3d second_translation = first_from_second->translation;
  if (unit_translation) {
    if (!(second_translation.norm() > 1e-12)) return -1;
    second_translation.normalize();
  }

  ceres::Problem problem;  // owns the costs, the loss and the manifolds
  ceres::LossFunction* loss =
      geometry_internal::CreateLoss(options.loss, options.loss_scale_deg * kRadiansPerDegree)
          .release();
  for (size_t point_index = 0; point_index < points.size(); ++point_index) {
    const RelativeCorrespondence& correspondence =
        correspondences[point_correspondence[point_index]];
    double* point = points[point_index].data();
    problem.AddResidualBlock(
        new geometry_internal::BundleBearingCost(correspondence.bearing1_in_cam,
                                                 body_from_cam[correspondence.camera1]),
        loss, first_rotation.coeffs().data(), first_translation.data(), point);
    problem.AddResidualBlock(
        new geometry_internal::BundleBearingCost(correspondence.bearing2_in_cam,
                                                 body_from_cam[correspondence.camera2]),
        loss, second_rotation.coeffs().data(), second_translation.data(), point);
  }
  problem.SetParameterBlockConstant(first_rotation.coeffs().data());
  problem.SetParameterBlockConstant(first_translation.data());
  problem.SetManifold(second_rotation.coeffs().data(), new ceres::EigenQuaternionManifold);
  if (unit_translation) {
    problem.SetManifold(second_translation.data(), new ceres::SphereManifold<3>);
  }

  ceres::Solver::Options solver_options;
  solver_options.linear_solver_type = ceres::DENSE_SCHUR;
  auto ordering = std::make_shared<ceres::ParameterBlockOrdering>();
  for (Eigen::Vector3d& point : points) ordering->AddElementToGroup(point.data(), 0);
  ordering->AddElementToGroup(first_rotation.coeffs().data(), 1);
  ordering->AddElementToGroup(first_translation.data(), 1);
  ordering->AddElementToGroup(second_rotation.coeffs().data(), 1);
  ordering->AddElementToGroup(second_translation.data(), 1);
  solver_options.linear_solver_ordering = ordering;
  solver_options.max_num_iterations = options.max_iterations;
  solver_options.num_threads = options.num_threads;
  solver_options.function_tolerance = 1e-10;
  solver_options.parameter_tolerance = 1e-10;
  solver_options.logging_type = ceres::SILENT;
  solver_options.minimizer_progress_to_stdout = false;
  ceres::Solver::Summary summary;
  ceres::Solve(solver_options, &problem, &summary);
  if (summary.IsSolutionUsable()) {
    *first_from_second = Rigid3d(second_rotation, second_translation);
  }
  return static_cast<int>(summary.iterations.size()) - 1;
}

// RANSAC inliers to the final result: refinement, then inlier marking with
// the final threshold.
std::optional<RelativePoseResult> Finish(const RelativePoseOptions& options,
                                         const std::vector<Rigid3d>& body_from_cam,
                                         const std::vector<RelativeCorrespondence>& checked,
                                         const Rigid3d& ransac_pose,
                                         const std::vector<int>& ransac_inliers,
                                         int ransac_iterations, bool unit_translation) {
  if (static_cast<int>(ransac_inliers.size()) < options.min_inliers) return std::nullopt;
  RelativePoseResult result;
  result.first_from_second = ransac_pose;
  result.ransac_iterations = ransac_iterations;
  if (unit_translation && result.first_from_second.translation.norm() > 0.0) {
    result.first_from_second.translation.normalize();
  }
  std::vector<std::optional<Eigen::Vector3d>> points;
  if (options.refine) {
    // Round one on the RANSAC inliers, round two on the inliers of the
    // refined pose (the minimal-sample model misjudges borderline matches).
    std::vector<bool> mask(checked.size(), false);
    for (int index : ransac_inliers) mask[index] = true;
    double threshold = options.ransac_max_error_deg;
    for (int round = 0; round < 2; ++round) {
      RelativePoseResult marks;
      MarkInliers(body_from_cam, checked, result.first_from_second, threshold, &marks, &points);
      if (round > 0) mask = marks.inlier_mask;
      const int iterations = RefineTwoView(options, body_from_cam, checked, mask, points,
                                           unit_translation, &result.first_from_second);
      result.refinement_iterations += std::max(0, iterations);
      threshold = options.max_error_deg;
    }
  }
  const double threshold = options.refine ? options.max_error_deg : options.ransac_max_error_deg;
  if (MarkInliers(body_from_cam, checked, result.first_from_second, threshold, &result, &points) <
      options.min_inliers) {
    return std::nullopt;
  }
  return result;
}

template <typename Problem>
bool RunRansac(const RelativePoseOptions& options, const std::shared_ptr<Problem>& problem,
               Rigid3d* first_from_second, std::vector<int>* inliers, int* iterations) {
  opengv::sac::Ransac<Problem> ransac;
  ransac.sac_model_ = problem;
  // OpenGV scores a match by (1 - cos) summed over both rays.
  ransac.threshold_ = 2.0 * (1.0 - std::cos(options.ransac_max_error_deg * kRadiansPerDegree));
  ransac.max_iterations_ = options.ransac_max_iterations;
  ransac.probability_ = options.ransac_confidence;
  if (!ransac.computeModel(0)) return false;
  const opengv::transformation_t& model = ransac.model_coefficients_;
  if (!model.allFinite()) return false;
  const Eigen::Matrix3d rotation = model.leftCols<3>();
  *first_from_second = Rigid3d(Eigen::Quaterniond(rotation), model.col(3));
  *inliers = ransac.inliers_;
  *iterations = ransac.iterations_;
  return true;
}

int SampleSize(GeneralizedRelativeSolver solver) {
  switch (solver) {
    case GeneralizedRelativeSolver::kSixPoint:
      return 9;
    case GeneralizedRelativeSolver::kEigensolver:
      return 6;
    case GeneralizedRelativeSolver::kSeventeenPoint:
      return 17;
  }
  return 17;
}

int SampleSize(CentralRelativeSolver solver) {
  switch (solver) {
    case CentralRelativeSolver::kStewenius:
    case CentralRelativeSolver::kNister:
      return 8;
    case CentralRelativeSolver::kSevenPoint:
    case CentralRelativeSolver::kEightPoint:
      return 9;
  }
  return 9;
}

}  // namespace

std::string_view GeneralizedRelativeSolverName(GeneralizedRelativeSolver solver) {
  switch (solver) {
    case GeneralizedRelativeSolver::kSixPoint:
      return "sixpt";
    case GeneralizedRelativeSolver::kEigensolver:
      return "ge";
    case GeneralizedRelativeSolver::kSeventeenPoint:
      return "seventeenpt";
  }
  return "sixpt";
}

std::string_view CentralRelativeSolverName(CentralRelativeSolver solver) {
  switch (solver) {
    case CentralRelativeSolver::kStewenius:
      return "stewenius";
    case CentralRelativeSolver::kNister:
      return "nister";
    case CentralRelativeSolver::kSevenPoint:
      return "sevenpt";
    case CentralRelativeSolver::kEightPoint:
      return "eightpt";
  }
  return "stewenius";
}

void RelativePoseOptions::Check() const {
  if (!(ransac_max_error_deg > 0.0 && ransac_max_error_deg <= 45.0)) {
    ThrowInputError("ransac_max_error_deg", "must be in (0, 45]");
  }
  if (ransac_max_iterations < 1 || ransac_max_iterations > 1000000) {
    ThrowInputError("ransac_max_iterations", "must be in [1, 1000000]");
  }
  if (!(ransac_confidence > 0.0 && ransac_confidence < 1.0)) {
    ThrowInputError("ransac_confidence", "must be in (0, 1)");
  }
  if (min_inliers < 6) ThrowInputError("min_inliers", "must be at least 6");
  if (!(loss_scale_deg > 0.0 && loss_scale_deg <= 90.0)) {
    ThrowInputError("loss_scale_deg", "must be in (0, 90]");
  }
  if (max_iterations < 1 || max_iterations > 1000) {
    ThrowInputError("max_iterations", "must be in [1, 1000]");
  }
  if (!(max_error_deg > 0.0 && max_error_deg <= 45.0)) {
    ThrowInputError("max_error_deg", "must be in (0, 45]");
  }
  if (num_threads < 1 || num_threads > 256) ThrowInputError("num_threads", "must be in [1, 256]");
}

std::optional<RelativePoseResult> EstimateGeneralizedRelativePose(
    const RelativePoseOptions& options, const std::vector<Rigid3d>& body_from_cam,
    const std::vector<RelativeCorrespondence>& correspondences,
    const std::optional<Eigen::Quaterniond>& rotation_prior) {
  options.Check();
  if (body_from_cam.empty()) ThrowInputError("body_from_cam", "must not be empty");
  const std::vector<RelativeCorrespondence> checked =
      CheckedCorrespondences(correspondences, body_from_cam.size());
  const int needed = std::max(SampleSize(options.generalized_solver), options.min_inliers);
  if (static_cast<int>(checked.size()) < needed) return std::nullopt;

  opengv::bearingVectors_t bearings1;
  opengv::bearingVectors_t bearings2;
  std::vector<int> cameras1;
  std::vector<int> cameras2;
  for (const RelativeCorrespondence& correspondence : checked) {
    bearings1.push_back(correspondence.bearing1_in_cam);
    bearings2.push_back(correspondence.bearing2_in_cam);
    cameras1.push_back(correspondence.camera1);
    cameras2.push_back(correspondence.camera2);
  }
  opengv::translations_t offsets;
  opengv::rotations_t rotations;
  for (const Rigid3d& extrinsics : body_from_cam) {
    offsets.push_back(extrinsics.translation);
    rotations.push_back(extrinsics.rotation.toRotationMatrix());
  }
  const Eigen::Matrix3d prior = rotation_prior ? rotation_prior->normalized().toRotationMatrix()
                                               : Eigen::Matrix3d::Identity();
  // The adapter keeps references to the vectors above.
  opengv::relative_pose::NoncentralRelativeAdapter adapter(bearings1, bearings2, cameras1, cameras2,
                                                           offsets, rotations, prior);
  NoncentralProblem::Algorithm algorithm = NoncentralProblem::SIXPT;
  if (options.generalized_solver == GeneralizedRelativeSolver::kEigensolver) {
    algorithm = NoncentralProblem::GE;
  } else if (options.generalized_solver == GeneralizedRelativeSolver::kSeventeenPoint) {
    algorithm = NoncentralProblem::SEVENTEENPT;
  }
  // A fixed seed (randomSeed = false) keeps the estimate repeatable.
  auto problem = std::make_shared<NoncentralProblem>(adapter, algorithm, /*asCentral=*/false,
                                                     /*randomSeed=*/false);
  Rigid3d body1_from_body2;
  std::vector<int> inliers;
  int iterations = 0;
  if (!RunRansac(options, problem, &body1_from_body2, &inliers, &iterations)) return std::nullopt;
  return Finish(options, body_from_cam, checked, body1_from_body2, inliers, iterations,
                /*unit_translation=*/false);
}

std::optional<RelativePoseResult> EstimateCentralRelativePose(
    const RelativePoseOptions& options,
    const std::vector<RelativeCorrespondence>& correspondences) {
  options.Check();
  const std::vector<RelativeCorrespondence> checked =
      CheckedCorrespondences(correspondences, /*cameras=*/0);
  const int needed = std::max(SampleSize(options.central_solver), options.min_inliers);
  if (static_cast<int>(checked.size()) < needed) return std::nullopt;

  opengv::bearingVectors_t bearings1;
  opengv::bearingVectors_t bearings2;
  for (const RelativeCorrespondence& correspondence : checked) {
    bearings1.push_back(correspondence.bearing1_in_cam);
    bearings2.push_back(correspondence.bearing2_in_cam);
  }
  opengv::relative_pose::CentralRelativeAdapter adapter(bearings1, bearings2);
  CentralProblem::Algorithm algorithm = CentralProblem::STEWENIUS;
  switch (options.central_solver) {
    case CentralRelativeSolver::kStewenius:
      algorithm = CentralProblem::STEWENIUS;
      break;
    case CentralRelativeSolver::kNister:
      algorithm = CentralProblem::NISTER;
      break;
    case CentralRelativeSolver::kSevenPoint:
      algorithm = CentralProblem::SEVENPT;
      break;
    case CentralRelativeSolver::kEightPoint:
      algorithm = CentralProblem::EIGHTPT;
      break;
  }
  auto problem = std::make_shared<CentralProblem>(adapter, algorithm, /*randomSeed=*/false);
  Rigid3d cam1_from_cam2;
  std::vector<int> inliers;
  int iterations = 0;
  if (!RunRansac(options, problem, &cam1_from_cam2, &inliers, &iterations)) return std::nullopt;
  const std::vector<Rigid3d> identity_rig = {Rigid3d::Identity()};
  return Finish(options, identity_rig, checked, cam1_from_cam2, inliers, iterations,
                /*unit_translation=*/true);
}

}  // namespace mcoo
