#include "slam/geometry/pose_graph.h"

#include <algorithm>
#include <memory>
#include <sstream>

#include <ceres/manifold.h>
#include <ceres/problem.h>
#include <ceres/solver.h>

#include "graph/util/error.h"
#include "slam/geometry/ceres_costs.h"

namespace mcoo {

namespace {

Eigen::Matrix<double, 6, 6> CheckedSqrtInformation(const PoseGraphEdge& edge,
                                                   const std::string& name) {
  Eigen::Matrix<double, 6, 6> sqrt_information;
  if (!geometry_internal::SqrtInformation(edge.information, &sqrt_information)) {
    ThrowInputError(name + ".information", "must be symmetric positive definite");
  }
  return sqrt_information;
}

}  // namespace

void PoseGraphOptions::Check() const {
  if (!(loss_scale > 0.0)) ThrowInputError("loss_scale", "must be positive");
  if (max_iterations < 0 || max_iterations > 10000) {
    ThrowInputError("max_iterations", "must be in [0, 10000]");
  }
  if (!(function_tolerance > 0.0 && function_tolerance < 1.0)) {
    ThrowInputError("function_tolerance", "must be in (0, 1)");
  }
  if (num_threads < 1 || num_threads > 256) ThrowInputError("num_threads", "must be in [1, 256]");
}

std::string PoseGraphSummary::BriefReport() const {
  std::ostringstream report;
  report << "pose graph: " << num_poses << " poses, " << num_edges << " edges; cost "
         << initial_cost << " -> " << final_cost << ", " << iterations << " iterations"
         << (converged ? " (converged)" : "");
  return report.str();
}

PoseGraphSummary OptimizePoseGraph(const PoseGraphOptions& options,
                                   const std::vector<PoseGraphEdge>& edges,
                                   const std::vector<int>& fixed_nodes,
                                   std::vector<Rigid3d>* world_from_body) {
  options.Check();
  const int nodes = static_cast<int>(world_from_body->size());
  for (size_t index = 0; index < fixed_nodes.size(); ++index) {
    if (fixed_nodes[index] < 0 || fixed_nodes[index] >= nodes) {
      ThrowInputError("fixed_nodes[" + std::to_string(index) + "]", "must index the poses");
    }
  }
  std::vector<Eigen::Matrix<double, 6, 6>> sqrt_informations;
  for (size_t index = 0; index < edges.size(); ++index) {
    const PoseGraphEdge& edge = edges[index];
    const std::string name = "edges[" + std::to_string(index) + "]";
    if (edge.a < 0 || edge.a >= nodes) ThrowInputError(name + ".a", "must index the poses");
    if (edge.b < 0 || edge.b >= nodes) ThrowInputError(name + ".b", "must index the poses");
    if (edge.a == edge.b) ThrowInputError(name, "must connect two different poses");
    sqrt_informations.push_back(CheckedSqrtInformation(edge, name));
  }
  PoseGraphSummary summary;
  summary.num_edges = static_cast<int>(edges.size());
  if (edges.empty()) {
    summary.converged = true;
    return summary;
  }

  geometry_internal::PoseBlocks poses(*world_from_body);
  std::vector<bool> used(nodes, false);
  ceres::Problem problem;  // owns the costs, the loss and the manifolds
  ceres::LossFunction* loss =
      geometry_internal::CreateLoss(options.loss, options.loss_scale).release();
  for (size_t index = 0; index < edges.size(); ++index) {
    const PoseGraphEdge& edge = edges[index];
    problem.AddResidualBlock(
        geometry_internal::CreatePoseGraphCost(edge.a_from_b, sqrt_informations[index]).release(),
        loss, poses.rotation(edge.a), poses.translation(edge.a), poses.rotation(edge.b),
        poses.translation(edge.b));
    used[edge.a] = true;
    used[edge.b] = true;
  }
  std::vector<bool> fixed(nodes, false);
  for (int node : fixed_nodes) fixed[node] = true;
  if (fixed_nodes.empty()) {
    fixed[std::find(used.begin(), used.end(), true) - used.begin()] = true;
  }
  for (int index = 0; index < nodes; ++index) {
    if (!used[index]) continue;
    ++summary.num_poses;
    if (fixed[index]) {
      problem.SetParameterBlockConstant(poses.rotation(index));
      problem.SetParameterBlockConstant(poses.translation(index));
    } else {
      problem.SetManifold(poses.rotation(index), new ceres::EigenQuaternionManifold);
    }
  }

  ceres::Solver::Options solver_options;
  solver_options.linear_solver_type =
      ceres::IsSparseLinearAlgebraLibraryTypeAvailable(ceres::SUITE_SPARSE)
          ? ceres::SPARSE_NORMAL_CHOLESKY
          : ceres::DENSE_QR;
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
    for (int index = 0; index < nodes; ++index) {
      if (!used[index]) continue;
      (*world_from_body)[index] = poses.pose(static_cast<size_t>(index));
    }
  }
  return summary;
}

std::optional<CostEvaluation> EvaluatePoseGraphCost(const PoseGraphEdge& edge,
                                                    const Rigid3d& world_from_a,
                                                    const Rigid3d& world_from_b) {
  const Eigen::Matrix<double, 6, 6> sqrt_information = CheckedSqrtInformation(edge, "edge");
  const std::unique_ptr<ceres::CostFunction> cost =
      geometry_internal::CreatePoseGraphCost(edge.a_from_b, sqrt_information);
  return geometry_internal::EvaluateCostFunction(
      *cost, {world_from_a.rotation.coeffs().data(), world_from_a.translation.data(),
              world_from_b.rotation.coeffs().data(), world_from_b.translation.data()});
}

}  // namespace mcoo
