#include "slam/objects/ellipsoid_estimation.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "graph/util/error.h"

namespace mcoo::objects {
namespace {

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
    double params[9];
    for (int k = 0; k < 3; ++k) params[k] = truth.center[k] + 0.3 * n(rng);
    for (int k = 3; k < 6; ++k) params[k] = 0.5 * n(rng);
    for (int k = 6; k < 9; ++k) params[k] = std::log(truth.semi_axes[k - 6]) + 0.2 * n(rng);
    double residual[5];
    double jacobian[45];
    ASSERT_TRUE(
        EvaluateWassersteinResidual(o, 0.01, params, params + 3, params + 6, residual, jacobian));
    for (int c = 0; c < 9; ++c) {
      const double h = 1e-6;
      double plus[9], minus[9];
      std::copy(params, params + 9, plus);
      std::copy(params, params + 9, minus);
      plus[c] += h;
      minus[c] -= h;
      double r_plus[5], r_minus[5];
      ASSERT_TRUE(EvaluateWassersteinResidual(o, 0.01, plus, plus + 3, plus + 6, r_plus, nullptr));
      ASSERT_TRUE(
          EvaluateWassersteinResidual(o, 0.01, minus, minus + 3, minus + 6, r_minus, nullptr));
      for (int r = 0; r < 5; ++r) {
        const double numeric = (r_plus[r] - r_minus[r]) / (2.0 * h);
        EXPECT_NEAR(jacobian[r * 9 + c], numeric, 1e-4 * (1.0 + std::abs(numeric)))
            << "trial " << trial << " residual " << r << " parameter " << c;
      }
    }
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
TEST(EllipsoidRefineTest, SizePriorFixesTheDepthWithoutParallax) {
  const Ellipsoid truth = Truth();
  const Eigen::Vector3d eye(-6.0, -2.0, 1.6);
  std::mt19937_64 rng(11);
  std::vector<ObjectObservation> views;
  for (int k = 0; k < 5; ++k) views.push_back(Observe(truth, eye, 0.001, rng));
  Ellipsoid near = truth;
  near.center = eye + 0.6 * (truth.center - eye);
  near.semi_axes = 0.6 * truth.semi_axes;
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
  EllipsoidInitOptions init;
  init.min_semi_axis_m = 5.0;
  init.max_semi_axis_m = 1.0;
  EXPECT_THROW(init.Check(), InputError);
}

}  // namespace
}  // namespace mcoo::objects
