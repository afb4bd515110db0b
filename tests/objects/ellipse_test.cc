#include "slam/objects/ellipse.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include <gtest/gtest.h>
#include <unsupported/Eigen/MatrixFunctions>

#include "graph/util/error.h"
#include "slam/objects/hungarian.h"

namespace mcoo::objects {
namespace {

constexpr double kPi = 3.14159265358979323846;

Ellipse2d MakeEllipse(double cx, double cy, double a, double b, double angle) {
  Ellipse2d e;
  e.center = Eigen::Vector2d(cx, cy);
  e.semi_axes = Eigen::Vector2d(a, b);
  e.angle = angle;
  return e;
}

Gaussian2d RandomGaussian(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::uniform_real_distribution<double> axis(0.05, 1.5);
  return EllipseToGaussian(MakeEllipse(u(rng), u(rng), axis(rng), axis(rng), kPi * u(rng)));
}

// The Bures term computed independently: through Eigen's general matrix
// square root (Schur decomposition) instead of the 2x2 closed form.
double WassersteinViaMatrixSqrt(const Gaussian2d& a, const Gaussian2d& b) {
  const Eigen::Matrix2d root_a = a.covariance.sqrt();
  const Eigen::Matrix2d inner = (root_a * b.covariance * root_a).sqrt();
  return (a.mean - b.mean).squaredNorm() + a.covariance.trace() + b.covariance.trace() -
         2.0 * inner.trace();
}

// 1-D W2^2 by integrating (F1^-1(u) - F2^-1(u))^2 over u in (0, 1), with the
// Gaussian quantile from bisection on erfc: no closed form involved.
double Wasserstein1dNumeric(double m1, double s1, double m2, double s2) {
  auto quantile = [](double u) {
    double lo = -12.0, hi = 12.0;
    for (int i = 0; i < 80; ++i) {
      const double mid = 0.5 * (lo + hi);
      if (0.5 * std::erfc(-mid / std::sqrt(2.0)) < u) {
        lo = mid;
      } else {
        hi = mid;
      }
    }
    return 0.5 * (lo + hi);
  };
  const int n = 4000;
  double sum = 0.0;
  for (int i = 0; i < n; ++i) {
    const double u = (i + 0.5) / n;  // midpoint rule
    const double z = quantile(u);
    const double d = (m1 + s1 * z) - (m2 + s2 * z);
    sum += d * d;
  }
  return sum / n;
}

TEST(WassersteinTest, ClosedFormMatchesMatrixSquareRoots) {
  std::mt19937_64 rng(3);
  for (int trial = 0; trial < 200; ++trial) {
    const Gaussian2d a = RandomGaussian(rng);
    const Gaussian2d b = RandomGaussian(rng);
    EXPECT_NEAR(Wasserstein2Squared(a, b), WassersteinViaMatrixSqrt(a, b), 1e-9);
  }
}

TEST(WassersteinTest, OneDimensionalCaseMatchesQuantileIntegral) {
  // Diagonal covariances with one tiny axis reduce to the 1-D distance plus
  // the (known) contribution of the other axis.
  const double m1 = 0.3, s1 = 0.7, m2 = -0.4, s2 = 0.2;
  const double numeric = Wasserstein1dNumeric(m1, s1, m2, s2);
  EXPECT_NEAR(numeric, (m1 - m2) * (m1 - m2) + (s1 - s2) * (s1 - s2), 2e-3);
  Gaussian2d a, b;
  a.mean = Eigen::Vector2d(m1, 0.0);
  b.mean = Eigen::Vector2d(m2, 0.0);
  a.covariance = Eigen::Vector2d(s1 * s1, 0.25).asDiagonal();
  b.covariance = Eigen::Vector2d(s2 * s2, 0.25).asDiagonal();
  EXPECT_NEAR(Wasserstein2Squared(a, b), numeric, 2e-3);
}

TEST(WassersteinTest, Properties) {
  std::mt19937_64 rng(5);
  for (int trial = 0; trial < 100; ++trial) {
    const Gaussian2d a = RandomGaussian(rng);
    const Gaussian2d b = RandomGaussian(rng);
    EXPECT_NEAR(Wasserstein2Squared(a, a), 0.0, 1e-10);
    EXPECT_NEAR(Wasserstein2SquaredFrobenius(a, a), 0.0, 1e-12);
    EXPECT_NEAR(Wasserstein2Squared(a, b), Wasserstein2Squared(b, a), 1e-10);
    EXPECT_GE(Wasserstein2Squared(a, b), -1e-12);
    // Translating one Gaussian adds exactly the squared shift when the shapes agree.
    Gaussian2d shifted = a;
    shifted.mean += Eigen::Vector2d(0.3, -0.4);
    EXPECT_NEAR(Wasserstein2Squared(a, shifted), 0.25, 1e-9);
    // The Frobenius form bounds the exact distance from above.
    EXPECT_GE(Wasserstein2SquaredFrobenius(a, b), Wasserstein2Squared(a, b) - 1e-10);
  }
  // Equal orientation (commuting covariances): both forms agree.
  const Gaussian2d c = EllipseToGaussian(MakeEllipse(0, 0, 1.0, 0.3, 0.4));
  const Gaussian2d d = EllipseToGaussian(MakeEllipse(0.5, 0.1, 0.6, 0.5, 0.4));
  EXPECT_NEAR(Wasserstein2Squared(c, d), Wasserstein2SquaredFrobenius(c, d), 1e-10);
  EXPECT_NEAR(Wasserstein2Squared(c, d), 0.26 + 0.16 + 0.04, 1e-10);
}

TEST(WassersteinTest, SqrtSpd2SquaresBack) {
  std::mt19937_64 rng(9);
  for (int trial = 0; trial < 50; ++trial) {
    const Eigen::Matrix2d s = RandomGaussian(rng).covariance;
    const Eigen::Matrix2d root = SqrtSpd2(s);
    EXPECT_LT((root * root - s).norm(), 1e-10);
    EXPECT_LT((root - s.sqrt()).norm(), 1e-10);
  }
}

TEST(EllipseTest, GaussianAndDualConicRoundTrips) {
  const Ellipse2d e = MakeEllipse(0.2, -0.1, 0.5, 0.2, 0.3);
  const std::optional<Ellipse2d> back = GaussianToEllipse(EllipseToGaussian(e));
  ASSERT_TRUE(back);
  EXPECT_NEAR(back->center.x(), 0.2, 1e-12);
  EXPECT_NEAR(back->semi_axes.x(), 0.5, 1e-12);
  EXPECT_NEAR(back->semi_axes.y(), 0.2, 1e-12);
  EXPECT_NEAR(back->angle, 0.3, 1e-12);
  const Eigen::Matrix3d dual = EllipseToDualConic(e);
  const std::optional<Ellipse2d> from_dual = DualConicToEllipse(-3.0 * dual);  // any scale
  ASSERT_TRUE(from_dual);
  EXPECT_NEAR(from_dual->center.y(), -0.1, 1e-12);
  EXPECT_NEAR(from_dual->semi_axes.x(), 0.5, 1e-12);
  EXPECT_NEAR(from_dual->angle, 0.3, 1e-12);
  // Boundary points x satisfy x^T C x = 0 for the point conic C = (C*)^-1.
  const Eigen::Matrix3d conic = dual.inverse();
  for (int k = 0; k < 16; ++k) {
    const double t = 2.0 * kPi * k / 16;
    const Eigen::Vector2d local(0.5 * std::cos(t), 0.2 * std::sin(t));
    const Eigen::Vector2d p = e.center + Eigen::Rotation2Dd(0.3) * local;
    EXPECT_NEAR(p.homogeneous().dot(conic * p.homogeneous()), 0.0, 1e-9);
  }
  Gaussian2d bad;
  bad.covariance << 1.0, 0.0, 0.0, -1.0;
  EXPECT_FALSE(GaussianToEllipse(bad));
}

TEST(EllipseIoUTest, KnownCases) {
  const Ellipse2d e = MakeEllipse(0.1, 0.2, 0.6, 0.25, 0.7);
  EXPECT_NEAR(EllipseIoU(e, e), 1.0, 1e-9);
  EXPECT_EQ(EllipseIoU(e, MakeEllipse(5.0, 0.0, 0.6, 0.25, 0.7)), 0.0);
  // Tangent-free but overlapping bounding boxes, disjoint ellipses.
  EXPECT_NEAR(EllipseIoU(MakeEllipse(0, 0, 1, 0.1, 0), MakeEllipse(0, 0.3, 1, 0.1, 0)), 0.0, 1e-12);
  for (const double r1 : {0.1, 0.35, 0.8}) {
    const double r2 = 1.0;
    EXPECT_NEAR(EllipseIoU(MakeEllipse(0.3, 0.3, r1, r1, 0), MakeEllipse(0.3, 0.3, r2, r2, 1.0)),
                (r1 / r2) * (r1 / r2), 2e-4);
  }
  // An ellipse and the same ellipse rotated by 90 degrees: lens-shaped
  // intersection of area 4ab atan(b/a) (a > b), union 2 pi a b - that.
  const double a = 1.0, b = 0.4;
  const double intersection = 4.0 * a * b * std::atan(b / a);
  const double expected = intersection / (2.0 * kPi * a * b - intersection);
  EXPECT_NEAR(EllipseIoU(MakeEllipse(0, 0, a, b, 0), MakeEllipse(0, 0, a, b, kPi / 2)), expected,
              2e-4);
}

TEST(EllipseIoUTest, MatchesMonteCarlo) {
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::uniform_real_distribution<double> axis(0.2, 1.0);
  for (int trial = 0; trial < 20; ++trial) {
    const Ellipse2d e1 =
        MakeEllipse(0.3 * u(rng), 0.3 * u(rng), axis(rng), axis(rng), kPi * u(rng));
    const Ellipse2d e2 =
        MakeEllipse(0.3 * u(rng), 0.3 * u(rng), axis(rng), axis(rng), kPi * u(rng));
    int both = 0, any = 0;
    std::uniform_real_distribution<double> box(-1.4, 1.4);
    for (int i = 0; i < 200000; ++i) {
      const Eigen::Vector2d p(box(rng), box(rng));
      const bool in1 = e1.Contains(p);
      const bool in2 = e2.Contains(p);
      both += in1 && in2;
      any += in1 || in2;
    }
    const double mc = static_cast<double>(both) / any;
    EXPECT_NEAR(EllipseIoU(e1, e2), mc, 0.01) << "trial " << trial;
  }
}

TEST(EllipseIoUTest, WassersteinScoreCombinesBoth) {
  const Ellipse2d e = MakeEllipse(0, 0, 0.2, 0.1, 0);
  EXPECT_NEAR(WassersteinScore(e, e, 0.05), 1.0, 1e-9);
  const Ellipse2d moved = MakeEllipse(0.05, 0, 0.2, 0.1, 0);
  const double expected = EllipseIoU(e, moved) * std::exp(-0.05 / 0.05);
  EXPECT_NEAR(WassersteinScore(e, moved, 0.05), expected, 1e-9);
  EXPECT_EQ(WassersteinScore(e, MakeEllipse(2, 0, 0.2, 0.1, 0), 0.05), 0.0);
}

TEST(EllipseFitTest, RecoversEllipseUnderNoiseAndOutliers) {
  std::mt19937_64 rng(21);
  std::normal_distribution<double> noise(0.0, 0.004);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const Ellipse2d truth = MakeEllipse(0.15, -0.05, 0.4, 0.22, 0.5);
  std::vector<Eigen::Vector2d> points;
  const int inliers = 80;
  for (int k = 0; k < inliers; ++k) {
    const double t = 2.0 * kPi * k / inliers;
    const Eigen::Vector2d local(0.4 * std::cos(t), 0.22 * std::sin(t));
    points.push_back(truth.center + Eigen::Rotation2Dd(0.5) * local +
                     Eigen::Vector2d(noise(rng), noise(rng)));
  }
  // 20% outliers: scattered points inside and around the ellipse.
  for (int k = 0; k < inliers / 4; ++k) {
    points.push_back(truth.center + Eigen::Vector2d(0.6 * u(rng), 0.6 * u(rng)));
  }
  const std::optional<EllipseFitResult> fit = FitEllipseRobust(points);
  ASSERT_TRUE(fit);
  EXPECT_LT((fit->ellipse.center - truth.center).norm(), 0.01);
  EXPECT_NEAR(fit->ellipse.semi_axes.x(), 0.4, 0.01);
  EXPECT_NEAR(fit->ellipse.semi_axes.y(), 0.22, 0.01);
  EXPECT_NEAR(fit->ellipse.angle, 0.5, 0.05);
  EXPECT_GT(EllipseIoU(fit->ellipse, truth), 0.95);
  EXPECT_GE(fit->inlier_ratio, 0.75);
  // The plain direct fit is pulled off by the outliers: the robust one must win.
  const std::optional<Ellipse2d> plain = FitEllipseDirect(points);
  ASSERT_TRUE(plain);
  EXPECT_LT(EllipseIoU(*plain, truth), EllipseIoU(fit->ellipse, truth));
}

TEST(EllipseFitTest, RejectsDegenerateInput) {
  std::vector<Eigen::Vector2d> line;
  for (int k = 0; k < 20; ++k) line.emplace_back(0.1 * k, 0.2 * k);
  EXPECT_FALSE(FitEllipseRobust(line));
  EXPECT_FALSE(FitEllipseRobust({Eigen::Vector2d(0, 0), Eigen::Vector2d(1, 0)}));
  EllipseFitOptions options;
  options.min_inlier_ratio = 0.0;
  EXPECT_THROW(options.Check(), InputError);
}

TEST(HungarianTest, MatchesBruteForce) {
  std::mt19937_64 rng(4);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (int trial = 0; trial < 50; ++trial) {
    const int rows = 1 + trial % 5;
    const int cols = 1 + (trial / 5) % 5;
    Eigen::MatrixXd cost(rows, cols);
    for (int i = 0; i < rows; ++i) {
      for (int j = 0; j < cols; ++j) cost(i, j) = u(rng);
    }
    const std::vector<int> assignment = SolveAssignment(cost);
    double total = 0.0;
    int assigned = 0;
    std::vector<bool> used(static_cast<size_t>(cols), false);
    for (int i = 0; i < rows; ++i) {
      if (assignment[i] < 0) continue;
      EXPECT_FALSE(used[assignment[i]]);
      used[assignment[i]] = true;
      total += cost(i, assignment[i]);
      ++assigned;
    }
    EXPECT_EQ(assigned, std::min(rows, cols));
    // Brute force over injective maps of the smaller side.
    double best = 1e9;
    std::vector<int> perm(static_cast<size_t>(std::max(rows, cols)));
    for (size_t k = 0; k < perm.size(); ++k) perm[k] = static_cast<int>(k);
    do {
      double sum = 0.0;
      for (int i = 0; i < std::min(rows, cols); ++i) {
        sum += rows <= cols ? cost(i, perm[i]) : cost(perm[i], i);
      }
      best = std::min(best, sum);
    } while (std::next_permutation(perm.begin(), perm.end()));
    EXPECT_NEAR(total, best, 1e-12);
  }
  Eigen::MatrixXd score(2, 2);
  score << 0.9, 0.05, 0.8, 0.02;
  const std::vector<int> kept = MaximizeAssignment(score, 0.1);
  EXPECT_EQ(kept[0], 0);
  EXPECT_EQ(kept[1], -1);  // its only free column scores below the threshold
}

}  // namespace
}  // namespace mcoo::objects
