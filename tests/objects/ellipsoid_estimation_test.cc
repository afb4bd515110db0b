#include "slam/objects/ellipsoid_estimation.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <Eigen/Eigenvalues>

#include "graph/util/error.h"
#include "slam/objects/ground.h"

namespace mcoo::objects {
namespace {

// Checks a residual's analytic Jacobian (row-major: residual r, parameter p
// at r * params.size() + p) against central differences at `params`, to
// within tolerance * (1 + |numeric|). `evaluate(params, residuals,
// jacobian or nullptr)` returns whether the residual is defined there.
template <typename Evaluate>
void ExpectJacobianMatchesNumeric(const Evaluate& evaluate, const std::vector<double>& params,
                                  int residuals, double tolerance, const std::string& context) {
  const size_t n = params.size();
  const size_t m = static_cast<size_t>(residuals);
  std::vector<double> residual(m);
  std::vector<double> jacobian(m * n);
  ASSERT_TRUE(evaluate(params.data(), residual.data(), jacobian.data())) << context;
  const double h = 1e-6;
  for (size_t p = 0; p < n; ++p) {
    std::vector<double> plus = params;
    std::vector<double> minus = params;
    plus[p] += h;
    minus[p] -= h;
    std::vector<double> r_plus(m);
    std::vector<double> r_minus(m);
    ASSERT_TRUE(evaluate(plus.data(), r_plus.data(), nullptr)) << context;
    ASSERT_TRUE(evaluate(minus.data(), r_minus.data(), nullptr)) << context;
    for (size_t r = 0; r < m; ++r) {
      const double numeric = (r_plus[r] - r_minus[r]) / (2.0 * h);
      EXPECT_NEAR(jacobian[r * n + p], numeric, tolerance * (1.0 + std::abs(numeric)))
          << context << ": residual " << r << ", parameter " << p;
    }
  }
}

constexpr double kPi = 3.14159265358979323846;

Ellipsoid Truth() {
  Ellipsoid e;
  e.center = Eigen::Vector3d(10.0, 4.0, 0.9);
  e.semi_axes = Eigen::Vector3d(2.2, 0.9, 0.75);
  e.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(0.6, Eigen::Vector3d::UnitZ()));
  return e;
}

// An observation of `truth` from a camera at `eye` looking at the object,
// with the predicted ellipse perturbed by `noise` (plane units).
ObjectObservation Observe(const Ellipsoid& truth, const Eigen::Vector3d& eye, double noise,
                          std::mt19937_64& rng) {
  // Camera frame: z towards the object, y roughly down (world -z).
  const Eigen::Vector3d z = (truth.center - eye).normalized();
  const Eigen::Vector3d x = z.cross(Eigen::Vector3d::UnitZ()).normalized();
  const Eigen::Vector3d y = z.cross(x);
  Eigen::Matrix3d world_from_cam_rotation;
  world_from_cam_rotation << x, y, z;
  const Rigid3d world_from_cam(Eigen::Quaterniond(world_from_cam_rotation), eye);
  ObjectObservation o;
  // Tilt the plane axis a little off the object so the ellipse is off-centre.
  o.plane = MakeLocalPlane(world_from_cam, Eigen::Vector3d(0.05, -0.03, 1.0));
  o.plane_from_body = o.plane.plane_from_world;  // body = world here
  const std::optional<Ellipse2d> e = ProjectEllipsoid(truth, o.plane);
  EXPECT_TRUE(e);
  o.ellipse = *e;
  std::normal_distribution<double> n(0.0, 1.0);
  o.ellipse.center += noise * Eigen::Vector2d(n(rng), n(rng));
  o.ellipse.semi_axes = o.ellipse.semi_axes.cwiseProduct(
      Eigen::Vector2d(1.0 + noise * 2.0 * n(rng), 1.0 + noise * 2.0 * n(rng)));
  o.ellipse.angle += noise * n(rng);
  o.gaussian = EllipseToGaussian(o.ellipse);
  o.label = "car";
  o.score = 0.9;
  return o;
}

std::vector<ObjectObservation> Drive(const Ellipsoid& truth, int views, double noise,
                                     uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::vector<ObjectObservation> observations;
  for (int k = 0; k < views; ++k) {
    // Passing along the street at 1.6 m height.
    const Eigen::Vector3d eye(-6.0 + 3.0 * k, -2.0, 1.6);
    observations.push_back(Observe(truth, eye, noise, rng));
  }
  return observations;
}

std::vector<const ObjectObservation*> Pointers(const std::vector<ObjectObservation>& list) {
  std::vector<const ObjectObservation*> pointers;
  for (const ObjectObservation& o : list) pointers.push_back(&o);
  return pointers;
}

double CentreError(const Ellipsoid& a, const Ellipsoid& b) { return (a.center - b.center).norm(); }

// Sorted semi-axes, so that axis order and sign do not matter.
Eigen::Vector3d SortedAxes(const Ellipsoid& e) {
  Eigen::Vector3d axes = e.semi_axes;
  std::sort(axes.data(), axes.data() + 3);
  return axes;
}

TEST(WassersteinResidualTest, ZeroAtTruthAndSquaredNormIsW2) {
  std::mt19937_64 rng(1);
  const Ellipsoid truth = Truth();
  const ObjectObservation exact = Observe(truth, Eigen::Vector3d(0, -2, 1.6), 0.0, rng);
  const Eigen::AngleAxisd aa(truth.rotation);
  const Eigen::Vector3d angle_axis = aa.angle() * aa.axis();
  const Eigen::Vector3d log_axes = truth.semi_axes.array().log();
  double residual[5];
  ASSERT_TRUE(EvaluateWassersteinResidual(exact, 0.01, truth.center.data(), angle_axis.data(),
                                          log_axes.data(), residual, nullptr));
  for (double r : residual) EXPECT_NEAR(r, 0.0, 1e-8);

  const ObjectObservation noisy = Observe(truth, Eigen::Vector3d(0, -2, 1.6), 0.02, rng);
  ASSERT_TRUE(EvaluateWassersteinResidual(noisy, 0.01, truth.center.data(), angle_axis.data(),
                                          log_axes.data(), residual, nullptr));
  double squared = 0.0;
  for (double r : residual) squared += r * r;
  const Gaussian2d predicted = EllipseToGaussian(*ProjectEllipsoid(truth, noisy.plane));
  EXPECT_NEAR(squared * 1e-4, Wasserstein2SquaredFrobenius(predicted, noisy.gaussian), 1e-12);

  // An ellipsoid around the camera has no residual.
  Ellipsoid around = truth;
  around.center = Eigen::Vector3d(0, -2, 1.6);
  EXPECT_FALSE(EvaluateWassersteinResidual(noisy, 0.01, around.center.data(), angle_axis.data(),
                                           log_axes.data(), residual, nullptr));
}

TEST(WassersteinResidualTest, JacobianMatchesNumericDifferentiation) {
  std::mt19937_64 rng(2);
  std::normal_distribution<double> n(0.0, 1.0);
  const Ellipsoid truth = Truth();
  for (int trial = 0; trial < 10; ++trial) {
    const ObjectObservation o =
        Observe(truth, Eigen::Vector3d(-5.0 + trial, -2.0 - 0.3 * trial, 1.6), 0.02, rng);
    std::vector<double> params(9);
    for (int k = 0; k < 3; ++k) params[k] = truth.center[k] + 0.3 * n(rng);
    for (int k = 3; k < 6; ++k) params[k] = 0.5 * n(rng);
    for (int k = 6; k < 9; ++k) params[k] = std::log(truth.semi_axes[k - 6]) + 0.2 * n(rng);
    ExpectJacobianMatchesNumeric(
        [&](const double* x, double* residual, double* jacobian) {
          return EvaluateWassersteinResidual(o, 0.01, x, x + 3, x + 6, residual, jacobian);
        },
        params, 5, 1e-4, "trial " + std::to_string(trial));
  }
}

// The closed-form Jacobian's rotation part goes through the left Jacobian
// of SO(3), whose small-angle series and closed form meet at |w| = 0.01:
// check at no rotation, just below and above the switch (where the terms
// beyond the first order are below this tolerance) and near a half turn,
// for an ellipsoid with three distinct axes.
TEST(WassersteinResidualTest, JacobianMatchesNumericDifferentiationAtSmallAndLargeAngles) {
  std::mt19937_64 rng(12);
  const Ellipsoid truth = Truth();
  const ObjectObservation o = Observe(truth, Eigen::Vector3d(2.0, -3.0, 1.6), 0.02, rng);
  const Eigen::Vector3d axis = Eigen::Vector3d(0.3, -0.5, 0.8).normalized();
  for (const double angle : {0.0, 1e-6, 5e-3, 2e-2, 0.5, 3.0}) {
    std::vector<double> params(9);
    for (int k = 0; k < 3; ++k) {
      params[k] = truth.center[k] + 0.1 * (k + 1);
      params[3 + k] = angle * axis[k];
      params[6 + k] = std::log(truth.semi_axes[k]);
    }
    ExpectJacobianMatchesNumeric(
        [&](const double* x, double* residual, double* jacobian) {
          return EvaluateWassersteinResidual(o, 0.01, x, x + 3, x + 6, residual, jacobian);
        },
        params, 5, 1e-4, "angle " + std::to_string(angle));
  }
}

TEST(EllipsoidInitTest, LinearDualQuadricFromThreeViews) {
  const Ellipsoid truth = Truth();
  std::mt19937_64 rng(3);
  std::vector<ObjectObservation> views;
  views.push_back(Observe(truth, Eigen::Vector3d(0, -2, 1.6), 0.0, rng));
  views.push_back(Observe(truth, Eigen::Vector3d(8, -3, 1.4), 0.0, rng));
  views.push_back(Observe(truth, Eigen::Vector3d(16, 0, 2.5), 0.0, rng));
  const std::optional<Ellipsoid> estimate = InitializeEllipsoidFromConics(Pointers(views));
  ASSERT_TRUE(estimate);
  EXPECT_LT(CentreError(*estimate, truth), 1e-6);
  EXPECT_LT((SortedAxes(*estimate) - SortedAxes(truth)).norm(), 1e-6);
  EXPECT_LT(TotalWasserstein(Pointers(views), *estimate), 1e-12);
  // Two views are not enough for the linear method.
  views.pop_back();
  EXPECT_FALSE(InitializeEllipsoidFromConics(Pointers(views)));
}

TEST(EllipsoidInitTest, RayAndPointFallbacks) {
  const Ellipsoid truth = Truth();
  const std::vector<ObjectObservation> views = Drive(truth, 5, 0.0, 4);
  const std::optional<Ellipsoid> rays = InitializeEllipsoidFromRays(Pointers(views));
  ASSERT_TRUE(rays);
  // A rough start (the ellipse centres are not the projected centre, the
  // shape is regularized): within a few percent of the range...
  EXPECT_LT(CentreError(*rays, truth), 0.6);
  EXPECT_GT(SortedAxes(*rays)[2], 0.5 * truth.semi_axes.maxCoeff());
  EXPECT_LT(SortedAxes(*rays)[2], 1.5 * truth.semi_axes.maxCoeff());
  // ... from which the refinement converges to the truth.
  Ellipsoid refined = *rays;
  EllipsoidRefineOptions refine;
  refine.max_iterations = 100;
  refine.shape_prior_weight = 0.0;  // exact data: nothing to regularize
  RefineEllipsoid(Pointers(views), std::nullopt, refine, &refined);
  EXPECT_LT(CentreError(refined, truth), 0.02);
  EXPECT_LT((SortedAxes(refined) - SortedAxes(truth)).cwiseAbs().maxCoeff(), 0.03);
  // No parallax: one camera position.
  std::mt19937_64 rng(5);
  std::vector<ObjectObservation> same;
  same.push_back(Observe(truth, Eigen::Vector3d(0, -2, 1.6), 0.0, rng));
  same.push_back(Observe(truth, Eigen::Vector3d(0, -2, 1.6), 0.0, rng));
  EXPECT_FALSE(InitializeEllipsoidFromRays(Pointers(same)));

  // Points on the surface: centroid and principal extents.
  std::vector<Eigen::Vector3d> points;
  std::normal_distribution<double> n(0.0, 1.0);
  for (int i = 0; i < 400; ++i) {
    const Eigen::Vector3d unit = Eigen::Vector3d(n(rng), n(rng), n(rng)).normalized();
    points.push_back(truth.center + truth.rotation * unit.cwiseProduct(truth.semi_axes));
  }
  const std::optional<Ellipsoid> from_points = InitializeEllipsoidFromPoints(points);
  ASSERT_TRUE(from_points);
  EXPECT_LT(CentreError(*from_points, truth), 0.1);
  // Surface points have variance a^2/3: 2 sigma = 1.15 a.
  EXPECT_NEAR(from_points->semi_axes[0], 2.0 / std::sqrt(3.0) * 2.2, 0.2);
  EXPECT_FALSE(InitializeEllipsoidFromPoints({points[0], points[1]}));
}

TEST(EllipsoidRefineTest, RecoversPerturbedEllipsoid) {
  const Ellipsoid truth = Truth();
  const std::vector<ObjectObservation> views = Drive(truth, 8, 0.003, 6);
  Ellipsoid estimate = truth;
  estimate.center += Eigen::Vector3d(0.8, -0.6, 0.3);
  estimate.semi_axes = Eigen::Vector3d(1.5, 1.3, 1.1);
  estimate.rotation =
      Eigen::Quaterniond(Eigen::AngleAxisd(0.1, Eigen::Vector3d(0.2, 0.1, 1.0).normalized()));
  EllipsoidRefineOptions options;
  options.max_iterations = 100;
  const EllipsoidRefineSummary summary =
      RefineEllipsoid(Pointers(views), std::nullopt, options, &estimate);
  EXPECT_EQ(summary.residuals, 8);
  EXPECT_LT(summary.final_cost, summary.initial_cost);
  EXPECT_LT(CentreError(estimate, truth), 0.1);
  EXPECT_LT((SortedAxes(estimate) - SortedAxes(truth)).cwiseAbs().maxCoeff(), 0.15);
  EXPECT_GT(EllipsoidIoU(estimate, truth), 0.8);
  EXPECT_LT(summary.rms_wasserstein, 0.02);
}

TEST(EllipsoidRefineTest, GravityAlignedStaysUprightAndCentreTermPulls) {
  const Ellipsoid truth = Truth();
  const std::vector<ObjectObservation> views = Drive(truth, 6, 0.002, 7);
  Ellipsoid estimate = truth;
  estimate.center += Eigen::Vector3d(0.5, 0.5, 0.2);
  estimate.rotation =
      Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Eigen::Vector3d(0.3, 0.2, 1.0).normalized()));
  EllipsoidRefineOptions options;
  options.gravity_aligned = true;
  options.max_iterations = 100;
  RefineEllipsoid(Pointers(views), std::nullopt, options, &estimate);
  const Eigen::Vector3d z = estimate.rotation * Eigen::Vector3d::UnitZ();
  EXPECT_NEAR(z.z(), 1.0, 1e-9);
  EXPECT_LT(CentreError(estimate, truth), 0.1);

  // One view only: the centre's depth is free, the point centroid fixes it.
  std::vector<ObjectObservation> one(views.begin(), views.begin() + 1);
  Ellipsoid single = truth;
  single.center += Eigen::Vector3d(1.0, 1.0, 0.0);
  options.centre_weight_per_observation = 50.0;
  options.max_centre_weight = 50.0;
  const Eigen::Vector3d centroid = truth.center + Eigen::Vector3d(0.05, 0.0, 0.0);
  RefineEllipsoid(Pointers(one), centroid, options, &single);
  EXPECT_LT((single.center - centroid).norm(), 0.3);
}

// Seen from one place only, the outlines fix the angular size and leave the
// depth free: an ellipsoid 0.6 times as large at 0.6 times the distance
// projects the same. The class size prior picks the depth.
// Five views of `truth` from `eye`, and the projection-equivalent ellipsoid
// 0.6 times as large at 0.6 times the distance.
struct OnePlace {
  std::vector<ObjectObservation> views;
  Ellipsoid near;
};
OnePlace ViewsFromOnePlace(const Ellipsoid& truth, const Eigen::Vector3d& eye, uint64_t seed) {
  std::mt19937_64 rng(seed);
  OnePlace place;
  for (int k = 0; k < 5; ++k) place.views.push_back(Observe(truth, eye, 0.001, rng));
  place.near = truth;
  place.near.center = eye + 0.6 * (truth.center - eye);
  place.near.semi_axes = 0.6 * truth.semi_axes;
  return place;
}

TEST(EllipsoidRefineTest, RelativeErrorsRmsAndMedian) {
  // Nine exact views of the ellipsoid, three of them replaced by thin,
  // shifted outlines. Each observation's W2 / (a b), computed here from the
  // closed form with Eigen's matrix square roots.
  const Ellipsoid truth = Truth();
  std::vector<ObjectObservation> views = Drive(truth, 9, 0.0, 5);
  for (const int k : {1, 4, 7}) {
    views[k].ellipse.semi_axes =
        views[k].ellipse.semi_axes.cwiseProduct(Eigen::Vector2d(0.8, 0.02));
    views[k].ellipse.center += Eigen::Vector2d(0.02, -0.03 * k);
    views[k].gaussian = EllipseToGaussian(views[k].ellipse);
  }
  const auto sqrtm = [](const Eigen::Matrix2d& m) {
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> solver(m);
    return Eigen::Matrix2d(solver.eigenvectors() * solver.eigenvalues().cwiseSqrt().asDiagonal() *
                           solver.eigenvectors().transpose());
  };
  std::vector<double> relative;
  for (const ObjectObservation& o : views) {
    const std::optional<Ellipse2d> predicted = ProjectEllipsoid(truth, o.plane);
    ASSERT_TRUE(predicted);
    const Gaussian2d p = EllipseToGaussian(*predicted);
    const double w2 = (p.mean - o.gaussian.mean).squaredNorm() +
                      (sqrtm(p.covariance) - sqrtm(o.gaussian.covariance)).squaredNorm();
    relative.push_back(w2 / o.ellipse.semi_axes.prod());
  }
  double mean = 0.0;
  for (const double r : relative) mean += r / static_cast<double>(relative.size());
  std::vector<double> sorted = relative;
  std::sort(sorted.begin(), sorted.end());
  const RelativeWassersteinFit fit = RelativeWassersteinErrors(Pointers(views), truth);
  EXPECT_NEAR(fit.rms, std::sqrt(mean), 1e-6 * std::sqrt(mean));
  EXPECT_NEAR(fit.median, std::sqrt(sorted[4]), 1e-9);
  // The thin outlines dominate the root mean square, not the median.
  EXPECT_GT(fit.rms, 5.0);
  EXPECT_LT(fit.median, 1e-6);
  // An even count: the upper of the two middle values.
  views.pop_back();
  sorted = relative;
  sorted.pop_back();
  std::sort(sorted.begin(), sorted.end());
  EXPECT_NEAR(RelativeWassersteinErrors(Pointers(views), truth).median, std::sqrt(sorted[4]), 1e-9);
  // An error that is not a number counts as the worst for the median.
  views[0].gaussian.mean.x() = std::nan("");
  sorted = relative;
  sorted.pop_back();
  sorted[0] = std::numeric_limits<double>::infinity();
  std::sort(sorted.begin(), sorted.end());
  const RelativeWassersteinFit with_nan = RelativeWassersteinErrors(Pointers(views), truth);
  EXPECT_TRUE(std::isnan(with_nan.rms));
  EXPECT_NEAR(with_nan.median, std::sqrt(sorted[4]), 1e-9);
  EXPECT_EQ(RelativeWassersteinErrors({}, truth).rms, 0.0);
}

TEST(EllipsoidRefineTest, SizePriorFixesTheDepthWithoutParallax) {
  const Ellipsoid truth = Truth();
  const Eigen::Vector3d eye(-6.0, -2.0, 1.6);
  const auto [views, near] = ViewsFromOnePlace(truth, eye, 11);
  const double true_size = std::cbrt(truth.semi_axes.prod());

  EllipsoidRefineOptions options;
  options.max_iterations = 100;
  Ellipsoid free = near;
  RefineEllipsoid(Pointers(views), std::nullopt, options, &free);
  // Without a prior the projection-equivalent start stays where it is.
  EXPECT_GT(CentreError(free, truth), 0.25 * (truth.center - eye).norm());

  options.size_prior_m = true_size;
  options.size_prior_log_sigma = 0.2;
  Ellipsoid prior = near;
  const EllipsoidRefineSummary summary =
      RefineEllipsoid(Pointers(views), std::nullopt, options, &prior);
  EXPECT_EQ(summary.residuals, 5);
  // (The shape prior and the noise keep it from the exact truth.)
  EXPECT_LT(CentreError(prior, truth), 0.1 * (truth.center - eye).norm());
  EXPECT_NEAR(std::cbrt(prior.semi_axes.prod()), true_size, 0.1 * true_size);
  // The outlines still fit.
  EXPECT_LT(summary.relative_rms, 0.05);
}

TEST(AspectPriorTest, ZeroAtTheClassAspectInAnyYawAndJacobianMatchesNumeric) {
  // A sign plate's proportions: 0.7 x 0.1 x 2.5 m, upright.
  const double t_v = std::log(1.25 / std::sqrt(0.35 * 0.05));
  const double t_h = std::log(0.35 / 0.05);
  const Eigen::Vector3d up = Eigen::Vector3d::UnitZ();
  double residual[3];
  for (const double yaw : {0.0, 0.7, -2.0}) {
    for (const bool swapped : {false, true}) {
      // The long horizontal axis first or second: the outlines decide which.
      const double log_axes[3] = {std::log(swapped ? 0.05 : 0.35), std::log(swapped ? 0.35 : 0.05),
                                  std::log(1.25)};
      const double angle_axis[3] = {0.0, 0.0, yaw};
      EvaluateAspectPriorResidual(up, t_v, t_h, 2.0, angle_axis, log_axes, residual, nullptr);
      for (int k = 0; k < 3; ++k) EXPECT_NEAR(residual[k], 0.0, 1e-12) << "yaw " << yaw;
    }
  }
  // The vertical axis found by the rotation: the same plate lying along x
  // (its third axis) and turned up by 90 degrees about y.
  {
    const double log_axes[3] = {std::log(1.25), std::log(0.05), std::log(0.35)};
    const double angle_axis[3] = {0.0, 0.5 * kPi, 0.0};
    EvaluateAspectPriorResidual(up, t_v, t_h, 1.0, angle_axis, log_axes, residual, nullptr);
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(residual[k], 0.0, 1e-9);
  }
  // A round target is the plain shape prior: each log axis minus their mean.
  {
    const double log_axes[3] = {0.3, -0.2, 1.1};
    const double angle_axis[3] = {0.2, -0.1, 0.4};
    EvaluateAspectPriorResidual(up, 0.0, 0.0, 3.0, angle_axis, log_axes, residual, nullptr);
    const double mean = (0.3 - 0.2 + 1.1) / 3.0;
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(residual[k], 3.0 * (log_axes[k] - mean), 1e-12);
  }
  // A wrong aspect costs: a round ellipsoid against the plate's.
  {
    const double log_axes[3] = {0.0, 0.0, 0.0};
    const double angle_axis[3] = {0.0, 0.0, 0.0};
    EvaluateAspectPriorResidual(up, t_v, t_h, 1.0, angle_axis, log_axes, residual, nullptr);
    EXPECT_NEAR(residual[2], -2.0 / 3.0 * t_v, 1e-12);
    EXPECT_GT(std::abs(residual[0] - residual[1]), t_h - 1e-9);
  }
  // Jacobian against central differences, away from the axis switches.
  std::mt19937_64 rng(31);
  std::normal_distribution<double> n(0.0, 1.0);
  for (int trial = 0; trial < 10; ++trial) {
    const Eigen::Vector3d tilted_up = Eigen::Vector3d(0.1 * n(rng), 0.1 * n(rng), 1.0).normalized();
    const std::vector<double> params = {0.2 * n(rng),        0.2 * n(rng),
                                        3.0 * n(rng),        -1.0 + 0.1 * n(rng),
                                        -2.0 + 0.1 * n(rng), 0.5 + 0.1 * n(rng)};
    ExpectJacobianMatchesNumeric(
        [&](const double* x, double* r, double* jacobian) {
          EvaluateAspectPriorResidual(tilted_up, t_v, t_h, 1.7, x, x + 3, r, jacobian);
          return true;
        },
        params, 3, 1e-6, "trial " + std::to_string(trial));
  }
}

// A sign plate beside the street, seen from the road: its face is in every
// view, its thickness in none. The round shape prior makes the plate a
// slab; the class aspect keeps it thin.
TEST(AspectPriorTest, KeepsAPlateThinThatTheViewsLeaveFree) {
  Ellipsoid plate;
  plate.center = Eigen::Vector3d(10.0, 4.0, 1.6);
  plate.semi_axes = Eigen::Vector3d(0.35, 0.05, 1.25);
  plate.rotation = Eigen::Quaterniond::Identity();  // face towards the road (-y)
  std::mt19937_64 rng(32);
  std::vector<ObjectObservation> views;
  for (int k = 0; k < 8; ++k) {
    views.push_back(Observe(plate, Eigen::Vector3d(4.0 + 1.5 * k, -6.0, 1.6), 0.002, rng));
  }
  Ellipsoid start = plate;
  start.center += Eigen::Vector3d(0.1, -0.1, 0.05);
  start.semi_axes = Eigen::Vector3d(0.5, 0.5, 1.0);
  EllipsoidRefineOptions options;
  options.max_iterations = 100;
  Ellipsoid round = start;
  RefineEllipsoid(Pointers(views), std::nullopt, options, &round);
  options.up = Eigen::Vector3d::UnitZ();
  options.shape_prior_log_aspect = std::log(1.25 / std::sqrt(0.35 * 0.05));
  options.shape_prior_log_horizontal_aspect = std::log(0.35 / 0.05);
  Ellipsoid aspect = start;
  const EllipsoidRefineSummary summary =
      RefineEllipsoid(Pointers(views), std::nullopt, options, &aspect);
  const double round_thickness = SortedAxes(round)[0];
  const double aspect_thickness = SortedAxes(aspect)[0];
  EXPECT_GT(round_thickness, 3.0 * plate.semi_axes.y());
  EXPECT_LT(aspect_thickness, 2.0 * plate.semi_axes.y());
  EXPECT_GT(EllipsoidIoU(aspect, plate), EllipsoidIoU(round, plate) + 0.2);
  EXPECT_GT(EllipsoidIoU(aspect, plate), 0.5);
  // The face is what the views see, with or without the prior.
  EXPECT_NEAR(SortedAxes(aspect)[1], plate.semi_axes.x(), 0.1);
  EXPECT_NEAR(SortedAxes(aspect)[2], plate.semi_axes.z(), 0.15);
  EXPECT_LT(summary.relative_rms, 0.1);
}

// An ellipsoid standing on the ground plane z = 0.
Ellipsoid Grounded() {
  Ellipsoid e = Truth();
  e.center.z() = e.semi_axes.z();
  return e;
}

TEST(GroundSupportTest, LowestPointHeightMatchesSampledSurface) {
  std::mt19937_64 rng(21);
  std::normal_distribution<double> n(0.0, 1.0);
  for (int trial = 0; trial < 20; ++trial) {
    Ellipsoid e;
    e.center = Eigen::Vector3d(n(rng), n(rng), 2.0 + n(rng));
    e.semi_axes =
        Eigen::Vector3d(0.5 + std::abs(n(rng)), 0.3 + std::abs(n(rng)), 0.2 + std::abs(n(rng)));
    e.rotation = Eigen::Quaterniond(n(rng), n(rng), n(rng), n(rng)).normalized();
    const Eigen::Vector3d up = Eigen::Vector3d(0.1 * n(rng), 0.1 * n(rng), 1.0).normalized();
    const GroundPlane ground = GroundPlane::Through(Eigen::Vector3d(0.3, -0.2, 0.1), up);
    EXPECT_NEAR(ground.Height(Eigen::Vector3d(0.3, -0.2, 0.1)), 0.0, 1e-12);
    // Brute force: the lowest of many surface points.
    double lowest = std::numeric_limits<double>::infinity();
    for (int i = 0; i < 400; ++i) {
      for (int j = 0; j <= 200; ++j) {
        const double phi = 2.0 * kPi * i / 400.0;
        const double theta = kPi * j / 200.0;
        const Eigen::Vector3d unit(std::sin(theta) * std::cos(phi), std::sin(theta) * std::sin(phi),
                                   std::cos(theta));
        const Eigen::Vector3d x = e.center + e.rotation * e.semi_axes.cwiseProduct(unit);
        lowest = std::min(lowest, ground.Height(x));
      }
    }
    EXPECT_NEAR(LowestPointHeight(e, ground), lowest, 2e-3 * e.semi_axes.maxCoeff());
    EXPECT_LE(LowestPointHeight(e, ground), lowest + 1e-9);
  }
}

// Approaching an object from far ahead along the road: the rays barely
// change direction, so the ray initializer has no parallax and the
// looming (scale change) alone must fix the depth.
std::vector<ObjectObservation> Approach(const Ellipsoid& truth, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::vector<ObjectObservation> views;
  for (int k = 0; k < 6; ++k) {
    const Eigen::Vector3d eye(truth.center.x() - 40.0 + 2.0 * k, truth.center.y() - 1.5, 1.6);
    views.push_back(Observe(truth, eye, 0.0005, rng));
  }
  return views;
}

TEST(GroundSupportTest, GroundInitializerPlacesAnObjectWithoutParallax) {
  const Ellipsoid truth = Grounded();
  const std::vector<ObjectObservation> views = Approach(truth, 22);
  const GroundPlane ground;  // z = 0
  EXPECT_FALSE(InitializeEllipsoidFromRays(Pointers(views)));
  const std::optional<Ellipsoid> init = InitializeEllipsoidOnGround(Pointers(views), ground);
  ASSERT_TRUE(init);
  const double distance =
      (truth.center - views.front().plane.plane_from_world.Inverse().translation).norm();
  EXPECT_LT(CentreError(*init, truth), 0.05 * distance);
  EXPECT_NEAR(LowestPointHeight(*init, ground), 0.0, 1e-6);
  // One view is enough.
  const std::optional<Ellipsoid> single =
      InitializeEllipsoidOnGround(Pointers({views.back()}), ground);
  ASSERT_TRUE(single);
  EXPECT_LT(CentreError(*single, truth), 0.05 * distance);
  // A camera below the ground plane or an object above the horizon: none.
  EXPECT_FALSE(InitializeEllipsoidOnGround(
      Pointers(views), GroundPlane::Through(Eigen::Vector3d(0, 0, 5.0), Eigen::Vector3d::UnitZ())));
}

// Seen from one place, the outlines leave the depth free (as in
// SizePriorFixesTheDepthWithoutParallax): a projection-equivalent start 0.6
// times as far stays there, floating above the ground. Resting the object
// on the ground fixes the depth.
TEST(GroundSupportTest, GroundResidualFixesTheDepthWithoutParallax) {
  const Ellipsoid truth = Grounded();
  const Eigen::Vector3d eye(-6.0, -2.0, 1.6);
  const auto [views, near] = ViewsFromOnePlace(truth, eye, 23);
  const double distance = (truth.center - eye).norm();

  EllipsoidRefineOptions options;
  options.max_iterations = 100;
  Ellipsoid free = near;
  RefineEllipsoid(Pointers(views), std::nullopt, options, &free);
  EXPECT_GT(CentreError(free, truth), 0.25 * distance);
  EXPECT_GT(LowestPointHeight(free, GroundPlane()), 0.3);

  options.ground = GroundPlane();
  Ellipsoid grounded = near;
  const EllipsoidRefineSummary summary =
      RefineEllipsoid(Pointers(views), std::nullopt, options, &grounded);
  EXPECT_EQ(summary.residuals, 5);
  EXPECT_LT(CentreError(grounded, truth), 0.05 * distance);
  EXPECT_NEAR(LowestPointHeight(grounded, GroundPlane()), 0.0, 0.05);
  EXPECT_LT(summary.relative_rms, 0.05);
  // A ground 0.5 m higher (a raised verge) lifts the object and brings it nearer.
  options.ground = GroundPlane::Through(Eigen::Vector3d(0, 0, 0.5), Eigen::Vector3d::UnitZ());
  Ellipsoid raised = near;
  RefineEllipsoid(Pointers(views), std::nullopt, options, &raised);
  EXPECT_NEAR(LowestPointHeight(raised, *options.ground), 0.0, 0.05);
  EXPECT_LT((raised.center - eye).norm(), (grounded.center - eye).norm() - 0.5);
}

TEST(GroundSupportTest, GroundResidualAndJacobian) {
  std::mt19937_64 rng(24);
  std::normal_distribution<double> n(0.0, 1.0);
  for (int trial = 0; trial < 10; ++trial) {
    const Eigen::Vector3d up = Eigen::Vector3d(0.2 * n(rng), 0.2 * n(rng), 1.0).normalized();
    const GroundPlane ground = GroundPlane::Through(Eigen::Vector3d(n(rng), n(rng), n(rng)), up);
    std::vector<double> params(9);
    for (int k = 0; k < 3; ++k) params[k] = 2.0 * n(rng);
    for (int k = 3; k < 6; ++k) params[k] = 0.7 * n(rng);
    for (int k = 6; k < 9; ++k) params[k] = 0.5 * n(rng);
    const double scale = 7.0;
    double residual = 0.0;
    EvaluateGroundResidual(ground, scale, params.data(), params.data() + 3, params.data() + 6,
                           &residual, nullptr);
    // The residual is the scaled height of the lowest point.
    Ellipsoid e;
    e.center = Eigen::Vector3d(params[0], params[1], params[2]);
    const Eigen::Vector3d aa(params[3], params[4], params[5]);
    e.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(aa.norm(), aa.normalized()));
    e.semi_axes = Eigen::Vector3d(std::exp(params[6]), std::exp(params[7]), std::exp(params[8]));
    EXPECT_NEAR(residual, scale * LowestPointHeight(e, ground), 1e-9);
    ExpectJacobianMatchesNumeric(
        [&](const double* x, double* r, double* jacobian) {
          EvaluateGroundResidual(ground, scale, x, x + 3, x + 6, r, jacobian);
          return true;
        },
        params, 1, 1e-5, "trial " + std::to_string(trial));
  }
}

// A drive over a road with a 2% grade: road points under the car, kerbs,
// facades and trees beside it, and points on other cars; the body is 1.6 m
// above the road.
TEST(GroundSupportTest, BodyHeightFromRoadPoints) {
  std::mt19937_64 rng(25);
  std::normal_distribution<double> n(0.0, 1.0);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const double grade = 0.02;
  const auto road = [&](double x) { return grade * x; };
  std::vector<Rigid3d> poses;
  for (int k = 0; k < 40; ++k) {
    const double x = 2.0 * k;
    const Eigen::Quaterniond pitch(Eigen::AngleAxisd(-std::atan(grade), Eigen::Vector3d::UnitY()));
    poses.emplace_back(pitch, Eigen::Vector3d(x, 0.2 * n(rng), road(x) + 1.6));
  }
  std::vector<Eigen::Vector3d> points;
  for (int i = 0; i < 1500; ++i) {  // road, 2 cm noise
    const double x = 90.0 * (0.5 + 0.5 * u(rng)) - 5.0;
    points.emplace_back(x, 6.0 * u(rng), road(x) + 0.02 * n(rng));
  }
  for (int i = 0; i < 3000; ++i) {  // facades and trees at 7-12 m, from the ground up
    const double x = 90.0 * (0.5 + 0.5 * u(rng)) - 5.0;
    const double side = u(rng) > 0 ? 1.0 : -1.0;
    points.emplace_back(x, side * (7.0 + 2.5 * (1.0 + u(rng))),
                        road(x) + 8.0 * (0.5 + 0.5 * u(rng)));
  }
  for (int i = 0; i < 600; ++i) {  // parked cars beside the road, 0.3-1.5 m high
    const double x = 90.0 * (0.5 + 0.5 * u(rng)) - 5.0;
    points.emplace_back(x, 4.0 + 0.8 * u(rng), road(x) + 0.9 + 0.6 * u(rng));
  }
  const std::optional<double> height = EstimateBodyHeight(poses, points, Eigen::Vector3d::UnitZ());
  ASSERT_TRUE(height);
  EXPECT_NEAR(*height, 1.6, 0.02);
  // A rig whose body frame has y down finds the same height along -y.
  std::vector<Rigid3d> y_down;
  const Eigen::Quaterniond body_from_y_down(Eigen::AngleAxisd(-kPi / 2, Eigen::Vector3d::UnitX()));
  for (const Rigid3d& pose : poses)
    y_down.emplace_back(pose.rotation * body_from_y_down, pose.translation);
  const std::optional<double> height_y =
      EstimateBodyHeight(y_down, points, -Eigen::Vector3d::UnitY());
  ASSERT_TRUE(height_y);
  EXPECT_NEAR(*height_y, *height, 1e-9);
  // Nothing below the keyframes: no ground.
  std::vector<Eigen::Vector3d> above;
  for (const Eigen::Vector3d& p : points) {
    if (p.z() > road(p.x()) + 2.0) above.push_back(p);
  }
  EXPECT_FALSE(EstimateBodyHeight(poses, above, Eigen::Vector3d::UnitZ()));
  EXPECT_FALSE(EstimateBodyHeight({}, points, Eigen::Vector3d::UnitZ()));
  BodyHeightOptions bad;
  bad.bin_m = 0.0;
  EXPECT_THROW(EstimateBodyHeight(poses, points, Eigen::Vector3d::UnitZ(), bad), InputError);
  EXPECT_THROW(EstimateBodyHeight(poses, points, Eigen::Vector3d::Zero()), InputError);
  // Lengths whose normalization would underflow or overflow.
  EXPECT_THROW(EstimateBodyHeight(poses, points, Eigen::Vector3d(0, 0, 1e-200)), InputError);
  EXPECT_THROW(EstimateBodyHeight(poses, points, Eigen::Vector3d(0, 0, 1e200)), InputError);
  EXPECT_TRUE(EstimateBodyHeight(poses, points, Eigen::Vector3d(0, 0, 1e-50)));
}

// `observation` with its Gaussian moved by whitened noise of `sigma`: the
// mean by sigma per axis, the square root of the covariance by sigma in xx
// and yy and sigma / sqrt(2) in xy, so each of the Wasserstein residual's 5
// components (docs: [mean (2), sqrt-covariance xx, yy, sqrt(2) xy] / sigma)
// gets unit Gaussian noise.
ObjectObservation WithResidualNoise(const ObjectObservation& observation, double sigma,
                                    std::mt19937_64& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  ObjectObservation noisy = observation;
  noisy.gaussian.mean += sigma * Eigen::Vector2d(n(rng), n(rng));
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eigen(observation.gaussian.covariance);
  Eigen::Matrix2d root = eigen.eigenvectors() * eigen.eigenvalues().cwiseSqrt().asDiagonal() *
                         eigen.eigenvectors().transpose();
  const double xy = sigma * n(rng) / std::sqrt(2.0);
  root += Eigen::Matrix2d{{sigma * n(rng), xy}, {xy, sigma * n(rng)}};
  noisy.gaussian.covariance = root * root;
  return noisy;
}

// Options whose residual noise is `sigma` for every observation and whose
// loss stays quadratic, so the Gauss-Newton covariance is the estimator's.
EllipsoidRefineOptions PlainNoise(double sigma) {
  EllipsoidRefineOptions options;
  options.sigma = sigma;
  options.relative_sigma = 0.0;
  options.huber_scale = 1e3;
  options.max_iterations = 50;
  return options;
}

TEST(CentreCovarianceTest, MatchesTheSpreadOfRefinementsUnderResidualNoise) {
  const Ellipsoid truth = Truth();
  const std::vector<ObjectObservation> views = Drive(truth, 8, 0.0, 3);
  const EllipsoidRefineOptions options = PlainNoise(0.002);
  const std::optional<Eigen::Matrix3d> predicted =
      CentreCovariance(Pointers(views), std::nullopt, options, truth);
  ASSERT_TRUE(predicted);
  EXPECT_LT(((*predicted) - predicted->transpose()).cwiseAbs().maxCoeff(), 1e-15);

  // Monte Carlo: refine from the truth on noisy copies of the views.
  std::mt19937_64 rng(17);
  const int trials = 300;
  std::vector<Eigen::Vector3d> centres;
  for (int t = 0; t < trials; ++t) {
    std::vector<ObjectObservation> noisy;
    for (const ObjectObservation& o : views)
      noisy.push_back(WithResidualNoise(o, options.sigma, rng));
    Ellipsoid estimate = truth;
    ASSERT_EQ(RefineEllipsoid(Pointers(noisy), std::nullopt, options, &estimate).residuals, 8);
    centres.push_back(estimate.center);
  }
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const Eigen::Vector3d& c : centres) mean += c / trials;
  Eigen::Matrix3d spread = Eigen::Matrix3d::Zero();
  for (const Eigen::Vector3d& c : centres)
    spread += (c - mean) * (c - mean).transpose() / (trials - 1);
  // Whitened by the prediction, the spread is the identity up to sampling
  // (about 8% per eigenvalue for 300 trials).
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> p(*predicted);
  const Eigen::Matrix3d inverse_root = p.eigenvectors() *
                                       p.eigenvalues().cwiseSqrt().cwiseInverse().asDiagonal() *
                                       p.eigenvectors().transpose();
  const Eigen::Vector3d whitened =
      Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(inverse_root * spread * inverse_root)
          .eigenvalues();
  std::printf(
      "centre sigma predicted %.4f m, spread %.4f m; whitened eigenvalues %.3f %.3f %.3f\n",
      std::sqrt(p.eigenvalues().maxCoeff()),
      std::sqrt(Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(spread).eigenvalues().maxCoeff()),
      whitened[0], whitened[1], whitened[2]);
  EXPECT_GT(whitened.minCoeff(), 0.7);
  EXPECT_LT(whitened.maxCoeff(), 1.4);
  // The noise is small enough for the refinement to be unbiased.
  EXPECT_LT((mean - truth.center).norm(), 0.3 * std::sqrt(p.eigenvalues().maxCoeff()));
}

TEST(CentreCovarianceTest, DepthIsTheUncertainDirectionWithoutParallax) {
  const Ellipsoid truth = Truth();
  const EllipsoidRefineOptions options = PlainNoise(0.002);
  const std::optional<Eigen::Matrix3d> drive =
      CentreCovariance(Pointers(Drive(truth, 8, 0.0, 3)), std::nullopt, options, truth);
  ASSERT_TRUE(drive);
  // Five views from within 0.4 m of one place, 12 m away.
  std::mt19937_64 rng(5);
  std::vector<ObjectObservation> near;
  for (int k = 0; k < 5; ++k) {
    near.push_back(Observe(truth, Eigen::Vector3d(-1.0 + 0.1 * k, -2.0, 1.6), 0.0, rng));
  }
  const std::optional<Eigen::Matrix3d> narrow =
      CentreCovariance(Pointers(near), std::nullopt, options, truth);
  ASSERT_TRUE(narrow);
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> a(*drive), b(*narrow);
  const Eigen::Vector3d ray = (truth.center - Eigen::Vector3d(-0.8, -2.0, 1.6)).normalized();
  EXPECT_GT(std::abs(b.eigenvectors().col(2).dot(ray)), 0.95);
  EXPECT_GT(std::sqrt(b.eigenvalues()[2]), 5.0 * std::sqrt(a.eigenvalues()[2]));
  // One place exactly: the depth is free (the priors do not fix the scale).
  std::vector<ObjectObservation> same;
  for (int k = 0; k < 5; ++k)
    same.push_back(Observe(truth, Eigen::Vector3d(-1.0, -2.0, 1.6), 0.0, rng));
  const std::optional<Eigen::Matrix3d> free =
      CentreCovariance(Pointers(same), std::nullopt, options, truth);
  EXPECT_FALSE(free);
  // A centre term (map points) fixes it: at most the term's own sigma,
  // 1 / sqrt(w_c) with w_c = 0.2 per observation (1 m here).
  const std::optional<Eigen::Matrix3d> pinned =
      CentreCovariance(Pointers(same), truth.center, options, truth);
  ASSERT_TRUE(pinned);
  EXPECT_LE(std::sqrt(Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(*pinned).eigenvalues()[2]),
            1.0 + 1e-9);
  // Nothing usable: none.
  EXPECT_FALSE(CentreCovariance({}, std::nullopt, options, truth));
}

TEST(EllipsoidRefineTest, OptionsAreChecked) {
  EllipsoidRefineOptions options;
  options.sigma = 0.0;
  EXPECT_THROW(options.Check(), InputError);
  options = EllipsoidRefineOptions();
  options.size_prior_m = -1.0;
  EXPECT_THROW(options.Check(), InputError);
  options = EllipsoidRefineOptions();
  options.size_prior_log_sigma = 0.0;
  EXPECT_THROW(options.Check(), InputError);
  options = EllipsoidRefineOptions();
  options.ground_sigma_m = 0.0;
  EXPECT_THROW(options.Check(), InputError);
  options = EllipsoidRefineOptions();
  options.ground = GroundPlane{Eigen::Vector3d(0, 0, 2.0), 0.0};
  EXPECT_THROW(options.Check(), InputError);
  options = EllipsoidRefineOptions();
  options.shape_prior_log_aspect = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(options.Check(), InputError);
  options = EllipsoidRefineOptions();
  options.shape_prior_log_horizontal_aspect = -0.5;
  EXPECT_THROW(options.Check(), InputError);
  options = EllipsoidRefineOptions();
  options.up = Eigen::Vector3d::Zero();
  EXPECT_THROW(options.Check(), InputError);
  options.up = Eigen::Vector3d(0, 0, 1e200);
  EXPECT_THROW(options.Check(), InputError);
  EllipsoidInitOptions init;
  init.min_semi_axis_m = 5.0;
  init.max_semi_axis_m = 1.0;
  EXPECT_THROW(init.Check(), InputError);
}

}  // namespace
}  // namespace mcoo::objects
