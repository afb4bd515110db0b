#include "graph/geometry/rigid3.h"

#include <cmath>
#include <random>
#include <string>

#include <gtest/gtest.h>

namespace mcoo {
namespace {

Eigen::Matrix3d Exp(const Eigen::Vector3d& w) {
  const double angle = w.norm();
  if (angle == 0.0) return Eigen::Matrix3d::Identity();
  return Eigen::AngleAxisd(angle, w / angle).toRotationMatrix();
}

// The left Jacobian's own series, sum_k [w]x^k / (k+1)!, summed far past
// double precision: an independent value at any angle up to a few radians.
Eigen::Matrix3d LeftJacobianBySeries(const Eigen::Vector3d& w) {
  Eigen::Matrix3d sum = Eigen::Matrix3d::Zero();
  Eigen::Matrix3d power = Eigen::Matrix3d::Identity();
  double factorial = 1.0;
  for (int k = 0; k < 40; ++k) {
    factorial *= k + 1;
    sum += power / factorial;
    power = power * Skew(w);
  }
  return sum;
}

TEST(Skew, IsTheCrossProduct) {
  const Eigen::Vector3d v(0.3, -1.2, 2.5);
  const Eigen::Vector3d u(-0.7, 0.4, 1.1);
  EXPECT_LT((Skew(v) * u - v.cross(u)).norm(), 1e-15);
  EXPECT_LT((Skew(v) + Skew(v).transpose()).norm(), 1e-15);
}

// On both sides of the series' switch at |w| = 0.01, at no rotation and
// near a half turn: against the series summed to convergence (which tells
// the second-order term apart even at 0.005 rad), and against the
// definition Exp(w + h e_i) Exp(w)^T = Exp(h J e_i) by central differences.
TEST(LeftJacobianSo3, MatchesItsSeriesAndTheDefinition) {
  std::mt19937_64 rng(4);
  std::normal_distribution<double> n(0.0, 1.0);
  for (const double angle : {0.0, 1e-6, 5e-3, 0.0099, 0.0101, 0.3, 1.5, 3.0}) {
    Eigen::Vector3d axis(n(rng), n(rng), n(rng));
    axis.normalize();
    const Eigen::Vector3d w = angle * axis;
    const Eigen::Matrix3d jacobian = LeftJacobianSo3(w);
    const std::string context = "angle " + std::to_string(angle);
    EXPECT_LT((jacobian - LeftJacobianBySeries(w)).cwiseAbs().maxCoeff(), 1e-14) << context;
    const double h = 1e-6;
    for (int i = 0; i < 3; ++i) {
      const Eigen::Vector3d step = h * Eigen::Vector3d::Unit(i);
      const Eigen::Matrix3d plus = Exp(w + step) * Exp(w).transpose();
      const Eigen::Matrix3d minus = Exp(w - step) * Exp(w).transpose();
      const Eigen::AngleAxisd turn_plus(plus);
      const Eigen::AngleAxisd turn_minus(minus);
      const Eigen::Vector3d numeric =
          (turn_plus.angle() * turn_plus.axis() - turn_minus.angle() * turn_minus.axis()) /
          (2.0 * h);
      EXPECT_LT((jacobian.col(i) - numeric).norm(), 1e-8) << context << ", column " << i;
    }
  }
}

}  // namespace
}  // namespace mcoo
