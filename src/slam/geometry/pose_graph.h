#pragma once

#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "graph/geometry/rigid3.h"
#include "slam/geometry/bearing_residual.h"
#include "slam/geometry/robust_loss.h"

namespace mcoo {

// A relative-pose measurement between two nodes (odometry, covisibility or a
// loop closure): a_from_b = world_from_a^-1 * world_from_b.
struct PoseGraphEdge {
  int a = -1;  // index into the poses
  int b = -1;
  Rigid3d a_from_b;
  // Information (inverse covariance) of the error [rotation (rad, 3);
  // translation (m, 3)] of a_from_b; symmetric positive definite.
  Eigen::Matrix<double, 6, 6> information = Eigen::Matrix<double, 6, 6>::Identity();
};

struct PoseGraphOptions {
  RobustLoss loss = RobustLoss::kNone;  // kCauchy tolerates a few wrong loop closures
  double loss_scale = 1.0;              // whitened residual norm where down-weighting starts
  int max_iterations = 100;             // Levenberg-Marquardt iterations
  double function_tolerance = 1e-10;    // stop when the relative cost decrease falls below this
  int num_threads = 1;                  // Ceres threads (1 keeps results bit-for-bit repeatable)

  // Throws InputError naming the field that is out of range.
  void Check() const;
};

struct PoseGraphSummary {
  int num_poses = 0;  // poses touched by an edge
  int num_edges = 0;
  double initial_cost = 0.0;  // Ceres cost: 0.5 * sum of robustified whitened squared errors
  double final_cost = 0.0;
  int iterations = 0;
  bool converged = false;

  // One line: sizes, costs and iterations.
  std::string BriefReport() const;
};

// SE(3) pose-graph optimization (used after a loop closure): refines
// `world_from_body` in place so that the relative poses agree with the edges
// in the information-weighted least-squares sense. Nodes listed in
// `fixed_nodes` stay fixed; when it is empty the first node touched by an
// edge is fixed, removing the gauge freedom. Throws InputError for invalid
// options, node indices or information matrices.
PoseGraphSummary OptimizePoseGraph(const PoseGraphOptions& options,
                                   const std::vector<PoseGraphEdge>& edges,
                                   const std::vector<int>& fixed_nodes,
                                   std::vector<Rigid3d>* world_from_body);

// Evaluates the edge cost used by OptimizePoseGraph: parameter blocks
// [world_from_a rotation (4), translation (3), world_from_b rotation (4),
// translation (3)] in Ceres' ambient parameterization (see CostEvaluation).
// The 6D residual is sqrt(information) * [2 vec(dq); dt] of the error
// transform edge.a_from_b^-1 * world_from_a^-1 * world_from_b. Throws
// InputError when the information matrix is not positive definite.
std::optional<CostEvaluation> EvaluatePoseGraphCost(const PoseGraphEdge& edge,
                                                    const Rigid3d& world_from_a,
                                                    const Rigid3d& world_from_b);

}  // namespace mcoo
