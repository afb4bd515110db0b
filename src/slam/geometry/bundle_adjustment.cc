#include "slam/geometry/bundle_adjustment.h"

#include <algorithm>
#include <cmath>
#include <memory>
#include <sstream>
#include <string>

#include <ceres/manifold.h>
#include <ceres/ordered_groups.h>
#include <ceres/problem.h>
#include <ceres/solver.h>

#include "graph/util/error.h"
#include "slam/geometry/bearing_residual.h"
#include "slam/geometry/ceres_costs.h"

namespace mcoo {

namespace {

constexpr double kRadiansPerDegree = 3.14159265358979323846 / 180.0;
// Up to this many free keyframes the reduced camera system is solved densely.
constexpr int kMaxDenseSchurKeyframes = 40;

void CheckData(const BundleAdjustmentData& data) {
  const int keyframes = static_cast<int>(data.world_from_body.size());
  const int cameras = static_cast<int>(data.body_from_cam.size());
  const int points = static_cast<int>(data.points_in_world.size());
  if (!data.fixed_keyframes.empty() && data.fixed_keyframes.size() != data.world_from_body.size()) {
    ThrowInputError("fixed_keyframes", "must be empty or have one entry per keyframe");
  }
  for (size_t index = 0; index < data.observations.size(); ++index) {
    const BundleObservation& observation = data.observations[index];
    const std::string name = "observations[" + std::to_string(index) + "]";
    if (observation.keyframe < 0 || observation.keyframe >= keyframes) {
      ThrowInputError(name + ".keyframe", "must index world_from_body");
    }
    if (observation.camera < 0 || observation.camera >= cameras) {
      ThrowInputError(name + ".camera", "must index body_from_cam");
    }
    if (observation.point < 0 || observation.point >= points) {
      ThrowInputError(name + ".point", "must index points_in_world");
    }
    const double norm = observation.bearing_in_cam.norm();
    if (!std::isfinite(norm) || norm < 1e-12) {
      ThrowInputError(name + ".bearing_in_cam", "must be a finite non-zero vector");
    }
  }
}

Eigen::Vector3d PointInCam(const BundleAdjustmentData& data, const BundleObservation& observation) {
  const Rigid3d world_from_cam =
      data.world_from_body[observation.keyframe] * data.body_from_cam[observation.camera];
  return world_from_cam.Inverse() * data.points_in_world[observation.point];
}

double RmsErrorDeg(const BundleAdjustmentData& data) {
  if (data.observations.empty()) return 0.0;
  double squared_sum = 0.0;
  for (const BundleObservation& observation : data.observations) {
    const double error = AngleDeg(observation.bearing_in_cam, PointInCam(data, observation));
    squared_sum += error * error;
  }
  return std::sqrt(squared_sum / static_cast<double>(data.observations.size()));
}

}  // namespace

void BundleAdjustmentOptions::Check() const {
  if (!(loss_scale_deg > 0.0 && loss_scale_deg <= 90.0)) {
    ThrowInputError("loss_scale_deg", "must be in (0, 90]");
  }
  if (max_iterations < 0 || max_iterations > 10000) {
    ThrowInputError("max_iterations", "must be in [0, 10000]");
  }
  if (!(function_tolerance > 0.0 && function_tolerance < 1.0)) {
    ThrowInputError("function_tolerance", "must be in (0, 1)");
  }
  if (!(bearing_sigma_deg > 0.0 && bearing_sigma_deg <= 10.0)) {
    ThrowInputError("bearing_sigma_deg", "must be in (0, 10]");
  }
  if (!(outlier_chi2 > 0.0)) ThrowInputError("outlier_chi2", "must be positive");
  if (num_threads < 1 || num_threads > 256) ThrowInputError("num_threads", "must be in [1, 256]");
}

std::string BundleAdjustmentSummary::BriefReport() const {
  std::ostringstream report;
  report << "bundle adjustment: " << num_keyframes << " keyframes (" << num_fixed_keyframes
         << " fixed), " << num_points << " points, " << num_observations << " observations; cost "
         << initial_cost << " -> " << final_cost << ", rms " << initial_rms_error_deg << " -> "
         << final_rms_error_deg << " deg, " << iterations << " iterations"
         << (converged ? " (converged)" : "") << ", " << outlier_observations.size() << " outliers";
  return report.str();
}

BundleAdjustmentSummary BundleAdjust(const BundleAdjustmentOptions& options,
                                     BundleAdjustmentData* data) {
  options.Check();
  CheckData(*data);
  BundleAdjustmentSummary summary;
  summary.num_observations = static_cast<int>(data->observations.size());
  summary.initial_rms_error_deg = RmsErrorDeg(*data);
  if (data->observations.empty()) {
    summary.final_rms_error_deg = summary.initial_rms_error_deg;
    summary.converged = true;
    return summary;
  }

  const size_t keyframes = data->world_from_body.size();
  geometry_internal::PoseBlocks poses(data->world_from_body);
  std::vector<bool> keyframe_used(keyframes, false);
  std::vector<bool> point_used(data->points_in_world.size(), false);

  ceres::Problem problem;  // owns the costs, the loss and the manifolds
  ceres::LossFunction* loss =
      geometry_internal::CreateLoss(options.loss, options.loss_scale_deg * kRadiansPerDegree)
          .release();
  for (const BundleObservation& observation : data->observations) {
    problem.AddResidualBlock(
        new geometry_internal::BundleBearingCost(observation.bearing_in_cam.normalized(),
                                                 data->body_from_cam[observation.camera]),
        loss, poses.rotation(observation.keyframe), poses.translation(observation.keyframe),
        data->points_in_world[observation.point].data());
    keyframe_used[observation.keyframe] = true;
    point_used[observation.point] = true;
  }

  auto ordering = std::make_shared<ceres::ParameterBlockOrdering>();
  int free_keyframes = 0;
  for (size_t index = 0; index < keyframes; ++index) {
    if (!keyframe_used[index]) continue;
    ++summary.num_keyframes;
    ordering->AddElementToGroup(poses.rotation(index), 1);
    ordering->AddElementToGroup(poses.translation(index), 1);
    const bool fixed = !data->fixed_keyframes.empty() && data->fixed_keyframes[index];
    if (fixed) {
      ++summary.num_fixed_keyframes;
      problem.SetParameterBlockConstant(poses.rotation(index));
      problem.SetParameterBlockConstant(poses.translation(index));
    } else {
      ++free_keyframes;
      problem.SetManifold(poses.rotation(index), new ceres::EigenQuaternionManifold);
    }
  }
  for (size_t index = 0; index < point_used.size(); ++index) {
    if (!point_used[index]) continue;
    ++summary.num_points;
    ordering->AddElementToGroup(data->points_in_world[index].data(), 0);
  }

  ceres::Solver::Options solver_options;
  if (free_keyframes <= kMaxDenseSchurKeyframes) {
    solver_options.linear_solver_type = ceres::DENSE_SCHUR;
  } else if (ceres::IsSparseLinearAlgebraLibraryTypeAvailable(ceres::SUITE_SPARSE)) {
    solver_options.linear_solver_type = ceres::SPARSE_SCHUR;
  } else {
    solver_options.linear_solver_type = ceres::ITERATIVE_SCHUR;
  }
  solver_options.linear_solver_ordering = ordering;
  solver_options.max_num_iterations = options.max_iterations;
  solver_options.function_tolerance = options.function_tolerance;
  solver_options.num_threads = options.num_threads;
  solver_options.logging_type = ceres::SILENT;
  solver_options.minimizer_progress_to_stdout = false;
  ceres::Solver::Summary ceres_summary;
  ceres::Solve(solver_options, &problem, &ceres_summary);

  summary.initial_cost = ceres_summary.initial_cost;
  summary.final_cost = ceres_summary.final_cost;
  summary.iterations = std::max(0, static_cast<int>(ceres_summary.iterations.size()) - 1);
  summary.converged = ceres_summary.termination_type == ceres::CONVERGENCE;
  if (ceres_summary.IsSolutionUsable()) {
    for (size_t index = 0; index < keyframes; ++index) {
      if (!keyframe_used[index]) continue;
      data->world_from_body[index] = poses.pose(index);
    }
  }

  const double sigma_rad = options.bearing_sigma_deg * kRadiansPerDegree;
  for (size_t index = 0; index < data->observations.size(); ++index) {
    const BundleObservation& observation = data->observations[index];
    const Eigen::Vector3d point_in_cam = PointInCam(*data, observation);
    const bool in_front =
        point_in_cam.norm() > 0.0 && CosAngle(observation.bearing_in_cam, point_in_cam) > 0.0;
    const double chi2 =
        in_front ? BearingResidual(observation.bearing_in_cam, point_in_cam).squaredNorm() /
                       (sigma_rad * sigma_rad)
                 : 0.0;
    if (!in_front || chi2 > options.outlier_chi2) {
      summary.outlier_observations.push_back(static_cast<int>(index));
    }
  }
  summary.final_rms_error_deg = RmsErrorDeg(*data);
  return summary;
}

}  // namespace mcoo
