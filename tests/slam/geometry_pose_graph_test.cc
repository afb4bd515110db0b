// SE(3) pose-graph optimization on a loop with odometry drift.
#include <algorithm>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include "graph/util/error.h"
#include "slam/geometry/bearing_scene.h"
#include "slam/geometry/pose_graph.h"

namespace mcoo {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDegrees = kPi / 180.0;

// A closed loop of `count` poses on a 10 m circle, slightly hilly.
std::vector<Rigid3d> LoopTruth(int count) {
  std::vector<Rigid3d> poses;
  for (int i = 0; i < count; ++i) {
    const double angle = 2.0 * kPi * i / count;
    poses.emplace_back(
        Eigen::Quaterniond(Eigen::AngleAxisd(angle + kPi / 2.0, Eigen::Vector3d::UnitZ())),
        Eigen::Vector3d(10.0 * std::cos(angle), 10.0 * std::sin(angle), 0.5 * std::sin(2 * angle)));
  }
  return poses;
}

double RmsPositionError(const std::vector<Rigid3d>& estimate, const std::vector<Rigid3d>& truth) {
  double squared_sum = 0.0;
  for (size_t i = 0; i < truth.size(); ++i) {
    squared_sum += (estimate[i].translation - truth[i].translation).squaredNorm();
  }
  return std::sqrt(squared_sum / truth.size());
}

struct Graph {
  std::vector<Rigid3d> truth;
  std::vector<Rigid3d> initial;  // dead reckoning from the odometry
  std::vector<PoseGraphEdge> edges;
};

// Odometry with a yaw bias (0.4 degrees per step) and noise; one accurate
// loop-closure edge from the last pose back to the first. (A scale bias of
// the odometry would stay: one loop closure of a rigid graph cannot see it.)
Graph MakeGraph(uint64_t seed) {
  std::mt19937_64 rng(seed);
  Graph graph;
  const int count = 36;
  graph.truth = LoopTruth(count);
  graph.initial.push_back(graph.truth[0]);
  Eigen::Matrix<double, 6, 6> odometry_information = Eigen::Matrix<double, 6, 6>::Identity();
  odometry_information.topLeftCorner<3, 3>() *= 1.0 / std::pow(0.5 * kDegrees, 2);
  odometry_information.bottomRightCorner<3, 3>() *= 1.0 / std::pow(0.05, 2);
  for (int i = 0; i + 1 < count; ++i) {
    Rigid3d measured = graph.truth[i].Inverse() * graph.truth[i + 1];
    measured =
        measured *
        Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(0.4 * kDegrees, Eigen::Vector3d::UnitZ())),
                Eigen::Vector3d::Zero());
    measured = measured * RandomRigid(0.05 * kDegrees, 0.005, &rng);
    graph.edges.push_back(PoseGraphEdge{i, i + 1, measured, odometry_information});
    graph.initial.push_back(graph.initial.back() * measured);
  }
  PoseGraphEdge loop;
  loop.a = count - 1;
  loop.b = 0;
  loop.a_from_b = graph.truth[count - 1].Inverse() * graph.truth[0];
  loop.information = 100.0 * odometry_information;
  graph.edges.push_back(loop);
  return graph;
}

TEST(GeometryPoseGraph, LoopClosureRemovesDrift) {
  const Graph graph = MakeGraph(1);
  std::vector<Rigid3d> poses = graph.initial;
  const double initial_error = RmsPositionError(poses, graph.truth);
  ASSERT_GT(initial_error, 1.0);
  const PoseGraphSummary summary = OptimizePoseGraph(PoseGraphOptions(), graph.edges, {0}, &poses);
  EXPECT_EQ(summary.num_poses, 36);
  EXPECT_EQ(summary.num_edges, 36);
  EXPECT_TRUE(summary.converged);
  EXPECT_LT(summary.final_cost, 1e-2 * summary.initial_cost);
  EXPECT_LT(RmsPositionError(poses, graph.truth), 0.05 * initial_error);
  // The fixed node stays put, and the loop closes.
  EXPECT_EQ(poses[0].translation, graph.initial[0].translation);
  const Rigid3d loop_error = graph.edges.back().a_from_b.Inverse() * poses[35].Inverse() * poses[0];
  EXPECT_LT(loop_error.translation.norm(), 0.05);
  EXPECT_LT(RotationAngle(loop_error.rotation) / kDegrees, 0.5);
  EXPECT_FALSE(summary.BriefReport().empty());
}

TEST(GeometryPoseGraph, FixesTheFirstNodeByDefault) {
  const Graph graph = MakeGraph(2);
  std::vector<Rigid3d> poses = graph.initial;
  OptimizePoseGraph(PoseGraphOptions(), graph.edges, {}, &poses);
  EXPECT_EQ(poses[0].translation, graph.initial[0].translation);
  EXPECT_EQ(poses[0].rotation.coeffs(), graph.initial[0].rotation.coeffs());
  EXPECT_LT(RmsPositionError(poses, graph.truth),
            0.1 * RmsPositionError(graph.initial, graph.truth));
}

TEST(GeometryPoseGraph, CauchyLossToleratesAWrongLoopClosure) {
  Graph graph = MakeGraph(3);
  // A false loop closure claiming pose 18 sits on top of pose 0.
  PoseGraphEdge wrong;
  wrong.a = 0;
  wrong.b = 18;
  wrong.a_from_b = Rigid3d::Identity();
  wrong.information = graph.edges.back().information;
  graph.edges.push_back(wrong);
  std::vector<Rigid3d> plain = graph.initial;
  std::vector<Rigid3d> robust = graph.initial;
  OptimizePoseGraph(PoseGraphOptions(), graph.edges, {0}, &plain);
  PoseGraphOptions options;
  options.loss = RobustLoss::kCauchy;
  options.loss_scale = 3.0;
  OptimizePoseGraph(options, graph.edges, {0}, &robust);
  EXPECT_LT(RmsPositionError(robust, graph.truth), 0.5 * RmsPositionError(plain, graph.truth));
}

TEST(GeometryPoseGraph, RejectsBadEdgesNamingTheField) {
  const Graph graph = MakeGraph(4);
  std::vector<PoseGraphEdge> edges = graph.edges;
  edges[3].b = 99;
  std::vector<Rigid3d> poses = graph.initial;
  try {
    OptimizePoseGraph(PoseGraphOptions(), edges, {0}, &poses);
    ADD_FAILURE() << "expected InputError";
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.what()).find("edges[3].b"), std::string::npos);
  }
  edges = graph.edges;
  edges[1].information = -edges[1].information;
  EXPECT_THROW(OptimizePoseGraph(PoseGraphOptions(), edges, {0}, &poses), InputError);
  EXPECT_THROW(OptimizePoseGraph(PoseGraphOptions(), graph.edges, {77}, &poses), InputError);
}

}  // namespace
}  // namespace mcoo
