// Residuals and Jacobians of the bearing and pose-graph cost functions,
// checked against central differences of the costs themselves.
#include <cmath>
#include <functional>
#include <random>
#include <vector>

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include "graph/util/error.h"
#include "slam/geometry/bearing_residual.h"
#include "slam/geometry/bearing_scene.h"
#include "slam/geometry/pose_graph.h"
#include "slam/geometry/robust_loss.h"

namespace mcoo {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDegrees = kPi / 180.0;

using Blocks = std::vector<Eigen::VectorXd>;
using ResidualFunction = std::function<std::optional<CostEvaluation>(const Blocks&)>;

// Writes a pose's ambient parameters into blocks (rotation x y z w, translation).
void AppendPose(const Rigid3d& pose, Blocks* blocks) {
  blocks->push_back(pose.rotation.coeffs());
  blocks->push_back(pose.translation);
}

// Reads a pose back without renormalizing the quaternion, so that numeric
// differentiation sees exactly the ambient function the cost computes.
Rigid3d PoseFrom(const Blocks& blocks, size_t first) {
  Rigid3d pose;
  pose.rotation.coeffs() = blocks[first];
  pose.translation = blocks[first + 1];
  return pose;
}

// Compares every Jacobian of `evaluate` at `blocks` with central differences.
void ExpectJacobiansMatchNumeric(const ResidualFunction& evaluate, const Blocks& blocks,
                                 double tolerance = 1e-6) {
  const std::optional<CostEvaluation> analytic = evaluate(blocks);
  ASSERT_TRUE(analytic.has_value());
  ASSERT_EQ(analytic->jacobians.size(), blocks.size());
  const double step = 1e-6;
  for (size_t block = 0; block < blocks.size(); ++block) {
    const Eigen::MatrixXd& jacobian = analytic->jacobians[block];
    ASSERT_EQ(jacobian.rows(), analytic->residual.size());
    ASSERT_EQ(jacobian.cols(), blocks[block].size());
    Eigen::MatrixXd numeric(jacobian.rows(), jacobian.cols());
    for (Eigen::Index column = 0; column < blocks[block].size(); ++column) {
      Blocks plus = blocks;
      Blocks minus = blocks;
      plus[block](column) += step;
      minus[block](column) -= step;
      const std::optional<CostEvaluation> forward = evaluate(plus);
      const std::optional<CostEvaluation> backward = evaluate(minus);
      ASSERT_TRUE(forward && backward);
      numeric.col(column) = (forward->residual - backward->residual) / (2.0 * step);
    }
    const double scale = std::max(1.0, numeric.cwiseAbs().maxCoeff());
    EXPECT_LT((jacobian - numeric).cwiseAbs().maxCoeff(), tolerance * scale)
        << "block " << block << "\nanalytic:\n"
        << jacobian << "\nnumeric:\n"
        << numeric;
  }
}

TEST(GeometryCost, TangentBasisIsOrthonormalAndOrthogonalToTheBearing) {
  std::mt19937_64 rng(7);
  std::vector<Eigen::Vector3d> bearings = {Eigen::Vector3d::UnitX(), Eigen::Vector3d::UnitY(),
                                           Eigen::Vector3d::UnitZ(), -Eigen::Vector3d::UnitZ(),
                                           Eigen::Vector3d(1.0, 1.0, -3.0).normalized()};
  for (int i = 0; i < 100; ++i) bearings.push_back(RandomUnitVector(&rng));
  for (const Eigen::Vector3d& bearing : bearings) {
    const Eigen::Matrix<double, 3, 2> basis = TangentBasis(bearing);
    EXPECT_NEAR((basis.transpose() * basis - Eigen::Matrix2d::Identity()).norm(), 0.0, 1e-12);
    EXPECT_NEAR((basis.transpose() * bearing).norm(), 0.0, 1e-12);
    // Right-handed [e1 e2 b], so the residual has a fixed orientation.
    EXPECT_NEAR(basis.col(0).cross(basis.col(1)).dot(bearing), 1.0, 1e-12);
  }
}

TEST(GeometryCost, ResidualNormIsTheSineOfTheAngleInAnyDirection) {
  std::mt19937_64 rng(8);
  for (int i = 0; i < 200; ++i) {
    // Bearings everywhere, including the back hemisphere of a fisheye (z < 0).
    const Eigen::Vector3d bearing = RandomUnitVector(&rng);
    const double angle = std::uniform_real_distribution<double>(0.0, 80.0)(rng) * kDegrees;
    const Eigen::Vector3d axis = TangentBasis(bearing).col(0);
    const Eigen::Vector3d direction = 3.7 * (Eigen::AngleAxisd(angle, axis) * bearing);
    const Eigen::Vector2d residual = BearingResidual(bearing, direction);
    EXPECT_NEAR(residual.norm(), std::sin(angle), 1e-12);
    EXPECT_NEAR(AngleDeg(bearing, direction), angle / kDegrees, 1e-9);
  }
  EXPECT_NEAR(BearingResidual(-Eigen::Vector3d::UnitZ(), -2.0 * Eigen::Vector3d::UnitZ()).norm(),
              0.0, 1e-15);
  EXPECT_NEAR(CosAngle(Eigen::Vector3d::UnitX(), -Eigen::Vector3d::UnitX()), -1.0, 1e-15);
}

TEST(GeometryCost, RigPoseCostResidualMatchesTheProjectedPoint) {
  std::mt19937_64 rng(9);
  const std::vector<Rigid3d> rig = SurroundRigBodyFromCam(4, 0.8, 0.2);
  for (int i = 0; i < 20; ++i) {
    const Rigid3d world_from_body = RandomRigid(1.0, 5.0, &rng);
    const Rigid3d& body_from_cam = rig[i % 4];
    const Eigen::Vector3d point = world_from_body * (10.0 * RandomUnitVector(&rng));
    const Eigen::Vector3d bearing = RandomUnitVector(&rng);
    const std::optional<CostEvaluation> evaluation =
        EvaluateRigPoseBearingCost(bearing, body_from_cam, point, world_from_body);
    ASSERT_TRUE(evaluation);
    const Eigen::Vector3d in_cam = (world_from_body * body_from_cam).Inverse() * point;
    EXPECT_NEAR((evaluation->residual - BearingResidual(bearing, in_cam)).norm(), 0.0, 1e-12);

    const std::optional<CostEvaluation> bundle =
        EvaluateBundleBearingCost(bearing, body_from_cam, world_from_body, point);
    ASSERT_TRUE(bundle);
    EXPECT_NEAR((bundle->residual - evaluation->residual).norm(), 0.0, 1e-15);
  }
}

TEST(GeometryCost, RigPoseCostJacobiansMatchNumericDifferentiation) {
  std::mt19937_64 rng(10);
  const std::vector<Rigid3d> rig = SurroundRigBodyFromCam(4, 0.8, 0.2);
  for (int i = 0; i < 30; ++i) {
    const Rigid3d& body_from_cam = rig[i % 4];
    const Rigid3d world_from_body = RandomRigid(2.5, 4.0, &rng);
    const Eigen::Vector3d point = world_from_body * ((2.0 + i) * RandomUnitVector(&rng));
    // Observed bearings near, and far from, the predicted direction, beyond 90
    // degrees off the optical axis too.
    const Eigen::Vector3d in_cam = (world_from_body * body_from_cam).Inverse() * point;
    const Eigen::Vector3d bearing =
        i % 2 == 0 ? PerturbBearing(in_cam.normalized(), 0.01, &rng) : RandomUnitVector(&rng);
    Blocks blocks;
    AppendPose(world_from_body, &blocks);
    ExpectJacobiansMatchNumeric(
        [&](const Blocks& b) {
          return EvaluateRigPoseBearingCost(bearing, body_from_cam, point, PoseFrom(b, 0));
        },
        blocks);
  }
}

TEST(GeometryCost, BundleCostJacobiansMatchNumericDifferentiation) {
  std::mt19937_64 rng(11);
  const std::vector<Rigid3d> rig = SurroundRigBodyFromCam(3, 0.5, 0.0);
  for (int i = 0; i < 30; ++i) {
    const Rigid3d& body_from_cam = rig[i % 3];
    Rigid3d world_from_body = RandomRigid(3.0, 10.0, &rng);
    // A quaternion off the unit sphere: the ambient Jacobian must still be
    // the derivative of the function the cost evaluates.
    if (i % 5 == 0) world_from_body.rotation.coeffs() *= 1.1;
    const Eigen::Vector3d point = world_from_body.translation + (1.0 + i) * RandomUnitVector(&rng);
    const Eigen::Vector3d bearing = RandomUnitVector(&rng);
    Blocks blocks;
    AppendPose(world_from_body, &blocks);
    blocks.push_back(point);
    ExpectJacobiansMatchNumeric(
        [&](const Blocks& b) {
          return EvaluateBundleBearingCost(bearing, body_from_cam, PoseFrom(b, 0),
                                           Eigen::Vector3d(b[2]));
        },
        blocks);
  }
}

TEST(GeometryCost, BearingCostFailsOnlyAtTheCameraCentre) {
  const Rigid3d body_from_cam(Eigen::Quaterniond::Identity(), Eigen::Vector3d(1.0, 0.0, 0.0));
  EXPECT_FALSE(EvaluateRigPoseBearingCost(Eigen::Vector3d::UnitZ(), body_from_cam,
                                          Eigen::Vector3d(1.0, 0.0, 0.0), Rigid3d::Identity()));
  EXPECT_TRUE(EvaluateRigPoseBearingCost(Eigen::Vector3d::UnitZ(), body_from_cam,
                                         Eigen::Vector3d(1.0, 0.0, -1.0), Rigid3d::Identity()));
}

TEST(GeometryCost, PoseGraphCostIsZeroAtTheMeasurement) {
  std::mt19937_64 rng(12);
  const Rigid3d world_from_a = RandomRigid(1.0, 3.0, &rng);
  const Rigid3d a_from_b = RandomRigid(0.5, 2.0, &rng);
  PoseGraphEdge edge;
  edge.a = 0;
  edge.b = 1;
  edge.a_from_b = a_from_b;
  const std::optional<CostEvaluation> evaluation =
      EvaluatePoseGraphCost(edge, world_from_a, world_from_a * a_from_b);
  ASSERT_TRUE(evaluation);
  EXPECT_NEAR(evaluation->residual.norm(), 0.0, 1e-12);

  // A small rotation error about x shows up as that angle on the first axis.
  const Rigid3d rotated =
      world_from_a * a_from_b *
      Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(0.01, Eigen::Vector3d::UnitX())),
              Eigen::Vector3d::Zero());
  const std::optional<CostEvaluation> error = EvaluatePoseGraphCost(edge, world_from_a, rotated);
  ASSERT_TRUE(error);
  EXPECT_NEAR(error->residual(0), 0.01, 1e-6);
  EXPECT_NEAR(error->residual.tail<5>().norm(), 0.0, 1e-9);
}

TEST(GeometryCost, PoseGraphCostJacobiansMatchNumericDifferentiation) {
  std::mt19937_64 rng(13);
  for (int i = 0; i < 20; ++i) {
    PoseGraphEdge edge;
    edge.a = 0;
    edge.b = 1;
    edge.a_from_b = RandomRigid(0.8, 2.0, &rng);
    Eigen::Matrix<double, 6, 6> random = Eigen::Matrix<double, 6, 6>::Random();
    edge.information = random * random.transpose() + 0.5 * Eigen::Matrix<double, 6, 6>::Identity();
    const Rigid3d world_from_a = RandomRigid(2.0, 5.0, &rng);
    const Rigid3d world_from_b = world_from_a * edge.a_from_b * RandomRigid(0.2, 0.3, &rng);
    Blocks blocks;
    AppendPose(world_from_a, &blocks);
    AppendPose(world_from_b, &blocks);
    ExpectJacobiansMatchNumeric(
        [&](const Blocks& b) {
          return EvaluatePoseGraphCost(edge, PoseFrom(b, 0), PoseFrom(b, 2));
        },
        blocks);
  }
}

TEST(GeometryCost, PoseGraphCostRejectsAnIndefiniteInformation) {
  PoseGraphEdge edge;
  edge.information(2, 2) = -1.0;
  EXPECT_THROW(EvaluatePoseGraphCost(edge, Rigid3d::Identity(), Rigid3d::Identity()), InputError);
}

TEST(GeometryCost, RobustLossNamesRoundTrip) {
  for (RobustLoss loss : {RobustLoss::kNone, RobustLoss::kHuber, RobustLoss::kCauchy}) {
    EXPECT_EQ(ParseRobustLoss(RobustLossName(loss)), loss);
  }
  EXPECT_FALSE(ParseRobustLoss("tukey"));
}

}  // namespace
}  // namespace mcoo
