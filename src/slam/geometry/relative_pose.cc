#include "slam/geometry/relative_pose.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <memory>
#include <string>

#include <ceres/manifold.h>
#include <ceres/ordered_groups.h>
#include <ceres/problem.h>
#include <ceres/solver.h>
#include <ceres/sphere_manifold.h>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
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

namespace {

// Bearings at least this far in front (z of the unit vector) go onto the
// normalized plane for the homography.
constexpr double kMinPlaneZ = 0.2;

bool InFrontOfBoth(const RelativeCorrespondence& c) {
  return c.bearing1_in_cam.z() >= kMinPlaneZ && c.bearing2_in_cam.z() >= kMinPlaneZ;
}

// ORB-SLAM's truncated score of one transfer error.
double TransferScore(double error_deg, double sigma_deg, double chi2_bound) {
  const double chi2 = (error_deg / sigma_deg) * (error_deg / sigma_deg);
  return chi2 < chi2_bound ? 5.99 - chi2 : 0.0;
}

// Scores of a homography (x2 ~ H x1 on the normalized plane) and of a
// relative pose (cam1_from_cam2) as an essential matrix, on `checked`.
double HomographyScore(const Eigen::Matrix3d& H, const std::vector<RelativeCorrespondence>& checked,
                       double sigma_deg) {
  const Eigen::Matrix3d H_inv = H.inverse();
  double score = 0.0;
  for (const RelativeCorrespondence& c : checked) {
    if (!InFrontOfBoth(c)) continue;
    score += TransferScore(AngleDeg(H * c.bearing1_in_cam, c.bearing2_in_cam), sigma_deg, 5.99);
    score += TransferScore(AngleDeg(H_inv * c.bearing2_in_cam, c.bearing1_in_cam), sigma_deg, 5.99);
  }
  return score;
}

double EssentialScore(const Rigid3d& cam1_from_cam2,
                      const std::vector<RelativeCorrespondence>& checked, double sigma_deg) {
  Eigen::Matrix3d t_cross;
  const Eigen::Vector3d t = cam1_from_cam2.translation.normalized();
  t_cross << 0, -t.z(), t.y(), t.z(), 0, -t.x(), -t.y(), t.x(), 0;
  const Eigen::Matrix3d E = t_cross * cam1_from_cam2.rotation.toRotationMatrix();
  double score = 0.0;
  for (const RelativeCorrespondence& c : checked) {
    if (!InFrontOfBoth(c)) continue;
    // Angle of each bearing to the epipolar plane of the other.
    const Eigen::Vector3d n1 = E * c.bearing2_in_cam;
    const Eigen::Vector3d n2 = E.transpose() * c.bearing1_in_cam;
    const double e1 =
        std::asin(std::min(1.0, std::abs(c.bearing1_in_cam.dot(n1)) / std::max(n1.norm(), 1e-12)));
    const double e2 =
        std::asin(std::min(1.0, std::abs(c.bearing2_in_cam.dot(n2)) / std::max(n2.norm(), 1e-12)));
    score += TransferScore(e1 / kRadiansPerDegree, sigma_deg, 3.84);
    score += TransferScore(e2 / kRadiansPerDegree, sigma_deg, 3.84);
  }
  return score;
}

// The homography of the matches in front of both views; empty on failure.
std::optional<Eigen::Matrix3d> FitHomography(const RelativePoseOptions& options,
                                             const std::vector<RelativeCorrespondence>& checked) {
  std::vector<cv::Point2d> plane1;
  std::vector<cv::Point2d> plane2;
  for (const RelativeCorrespondence& c : checked) {
    if (!InFrontOfBoth(c)) continue;
    plane1.emplace_back(c.bearing1_in_cam.x() / c.bearing1_in_cam.z(),
                        c.bearing1_in_cam.y() / c.bearing1_in_cam.z());
    plane2.emplace_back(c.bearing2_in_cam.x() / c.bearing2_in_cam.z(),
                        c.bearing2_in_cam.y() / c.bearing2_in_cam.z());
  }
  if (static_cast<int>(plane1.size()) < std::max(4, options.min_inliers)) return std::nullopt;
  cv::Mat mask;
  const cv::Mat H = cv::findHomography(
      plane1, plane2, cv::RANSAC, std::tan(options.ransac_max_error_deg * kRadiansPerDegree), mask,
      options.ransac_max_iterations, options.ransac_confidence);
  if (H.empty() || cv::countNonZero(mask) < std::max(4, options.min_inliers)) return std::nullopt;
  Eigen::Matrix3d result;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) result(r, c) = H.at<double>(r, c);
  }
  if (!result.allFinite() || std::abs(result.determinant()) < 1e-12) return std::nullopt;
  return result;
}

std::optional<RelativePoseResult> PoseFromHomography(
    const RelativePoseOptions& options, const std::vector<RelativeCorrespondence>& checked,
    const Eigen::Matrix3d& H) {
  cv::Mat H_cv(3, 3, CV_64F);
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) H_cv.at<double>(r, c) = H(r, c);
  }
  std::vector<cv::Mat> rotations;
  std::vector<cv::Mat> translations;
  std::vector<cv::Mat> normals;
  cv::decomposeHomographyMat(H_cv, cv::Mat::eye(3, 3, CV_64F), rotations, translations, normals);
  const std::vector<Rigid3d> identity_rig = {Rigid3d::Identity()};
  // Up to four solutions; cheirality removes two. Over a plane the other two
  // explain the plane's matches equally well: matches off the plane decide,
  // after refinement, and a near tie is refused (ambiguous: wait for more
  // parallax or structure) rather than guessed.
  std::vector<RelativePoseResult> candidates;
  for (size_t k = 0; k < rotations.size(); ++k) {
    // OpenCV's (R, t) move points of view 1 into view 2: cam2_from_cam1.
    Eigen::Matrix3d R;
    Eigen::Vector3d t;
    for (int r = 0; r < 3; ++r) {
      t(r) = translations[k].at<double>(r);
      for (int c = 0; c < 3; ++c) R(r, c) = rotations[k].at<double>(r, c);
    }
    if (!(t.norm() > 1e-6)) continue;  // a pure rotation fixes no translation
    const Rigid3d cam1_from_cam2 =
        Rigid3d(Eigen::Quaterniond(R).normalized(), t.normalized()).Inverse();
    RelativePoseResult marks;
    std::vector<std::optional<Eigen::Vector3d>> points;
    if (MarkInliers(identity_rig, checked, cam1_from_cam2, options.ransac_max_error_deg, &marks,
                    &points) < options.min_inliers) {
      continue;
    }
    std::vector<int> inliers;
    for (size_t i = 0; i < marks.inlier_mask.size(); ++i) {
      if (marks.inlier_mask[i]) inliers.push_back(static_cast<int>(i));
    }
    if (std::optional<RelativePoseResult> refined =
            Finish(options, identity_rig, checked, cam1_from_cam2, inliers, 0, true)) {
      candidates.push_back(std::move(*refined));
    }
  }
  if (candidates.empty()) return std::nullopt;
  // Among the solutions with comparable support (>= 90% of the largest),
  // the one with the smallest RMS error wins if every other differing one
  // has at least 1.5 times its error: the wrong twin fits the matches off
  // the plane only roughly; on a pure plane both fit equally and none is
  // chosen.
  int most = 0;
  for (const RelativePoseResult& c : candidates) most = std::max(most, c.num_inliers);
  const RelativePoseResult* best = nullptr;
  for (const RelativePoseResult& c : candidates) {
    if (c.num_inliers >= 0.9 * most && (best == nullptr || c.rms_error_deg < best->rms_error_deg)) {
      best = &c;
    }
  }
  for (const RelativePoseResult& c : candidates) {
    if (&c == best || c.num_inliers < 0.9 * most) continue;
    const bool different =
        AngleDeg(best->first_from_second.translation, c.first_from_second.translation) > 1.0 ||
        RotationAngle(best->first_from_second.rotation * c.first_from_second.rotation.conjugate()) /
                kRadiansPerDegree >
            0.5;
    if (different && c.rms_error_deg < 1.5 * best->rms_error_deg) return std::nullopt;
  }
  return *best;
}

}  // namespace

std::string_view TwoViewModelName(TwoViewModel model) {
  return model == TwoViewModel::kHomography ? "homography" : "essential";
}

std::optional<RelativePoseResult> EstimateCentralHomographyPose(
    const RelativePoseOptions& options,
    const std::vector<RelativeCorrespondence>& correspondences) {
  options.Check();
  const std::vector<RelativeCorrespondence> checked =
      CheckedCorrespondences(correspondences, /*cameras=*/0);
  const std::optional<Eigen::Matrix3d> H = FitHomography(options, checked);
  if (!H) return std::nullopt;
  return PoseFromHomography(options, checked, *H);
}

std::optional<CentralTwoViewResult> EstimateCentralTwoViewPose(
    const RelativePoseOptions& options, const std::vector<RelativeCorrespondence>& correspondences,
    double homography_ratio_threshold) {
  options.Check();
  if (!(homography_ratio_threshold >= 0.0 && homography_ratio_threshold <= 1.0)) {
    ThrowInputError("homography_ratio_threshold", "must be in [0, 1]");
  }
  const std::vector<RelativeCorrespondence> checked =
      CheckedCorrespondences(correspondences, /*cameras=*/0);
  const double sigma_deg = options.ransac_max_error_deg / std::sqrt(5.99);
  const std::optional<RelativePoseResult> essential =
      EstimateCentralRelativePose(options, correspondences);
  const std::optional<Eigen::Matrix3d> H = FitHomography(options, checked);
  const double s_e =
      essential ? EssentialScore(essential->first_from_second, checked, sigma_deg) : 0.0;
  const double s_h = H ? HomographyScore(*H, checked, sigma_deg) : 0.0;
  if (s_e + s_h <= 0.0) return std::nullopt;
  CentralTwoViewResult result;
  result.homography_ratio = s_h / (s_h + s_e);
  const bool prefer_homography = result.homography_ratio > homography_ratio_threshold;
  std::optional<RelativePoseResult> from_homography;
  if (H && (prefer_homography || !essential))
    from_homography = PoseFromHomography(options, checked, *H);
  if (prefer_homography && from_homography) {
    result.pose = std::move(*from_homography);
    result.model = TwoViewModel::kHomography;
    return result;
  }
  if (essential) {
    result.pose = *essential;
    result.model = TwoViewModel::kEssential;
    return result;
  }
  if (from_homography) {
    result.pose = std::move(*from_homography);
    result.model = TwoViewModel::kHomography;
    return result;
  }
  return std::nullopt;
}

}  // namespace mcoo
