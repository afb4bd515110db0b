#pragma once

#include <optional>
#include <vector>

#include <Eigen/Core>

#include "slam/objects/ellipsoid.h"
#include "slam/objects/object_observation.h"

namespace mcoo::objects {

// Estimation of one ellipsoid from its observations: linear initialization,
// fallbacks, and the Ceres refinement on Wasserstein residuals. The
// observations' planes must be current (ObjectMapper re-derives them from
// the keyframe poses before calling these).

// A supporting plane, the ground: the points x with normal.dot(x) + offset
// = 0, `normal` a unit vector pointing up (away from the ground, towards the
// cameras).
struct GroundPlane {
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();
  double offset = 0.0;

  // Signed height of `x` above the plane.
  double Height(const Eigen::Vector3d& x) const { return normal.dot(x) + offset; }
  // The plane through `point` with the (normalized) `up` direction.
  static GroundPlane Through(const Eigen::Vector3d& point, const Eigen::Vector3d& up);
};

// Height of the lowest point of `ellipsoid` above `ground` (negative when it
// reaches below): n.c + d - sqrt(n^T R diag(a^2) R^T n).
double LowestPointHeight(const Ellipsoid& ellipsoid, const GroundPlane& ground);

struct EllipsoidInitOptions {
  double min_parallax_deg = 2.0;  // rays closer in angle than this do not fix the centre
  double min_semi_axis_m = 0.05;  // initial semi-axes are clamped to [min, max]
  double max_semi_axis_m = 20.0;
  int min_points = 5;  // fewest map points for the point fallback

  // Throws InputError naming the field that is out of range.
  void Check() const;
};

// The linear dual-quadric estimate (Rubino et al.): every observation's dual
// conic C*_i ~ P_i Q* P_i^T is linear in the 10 entries of Q*, with one
// unknown scale per view; the null vector of the stacked system (after
// normalizing the world around the observations) gives Q*. Needs three or
// more observations; nullopt when the system is degenerate or its solution
// is not an ellipsoid in front of every camera.
std::optional<Ellipsoid> InitializeEllipsoidFromConics(
    const std::vector<const ObjectObservation*>& observations,
    const EllipsoidInitOptions& options = {});

// The centre as the least-squares intersection of the rays through the
// ellipses' centres, and the shape as the 3x3 covariance whose projections
// B_i^T S B_i best match every ellipse scaled to the ray depth. Works with
// two views of enough parallax (a regularizer towards a sphere fills
// directions no view constrains). nullopt without parallax.
std::optional<Ellipsoid> InitializeEllipsoidFromRays(
    const std::vector<const ObjectObservation*>& observations,
    const EllipsoidInitOptions& options = {});

// An object standing on `ground`, from views with or without parallax: in
// every observation the lowest ray through its ellipse meets the ground at
// the contact point, whose horizontal distance fixes the depth of the centre
// along the ray through the ellipse centre; the centre is the median over
// the observations, the shape is fitted as in InitializeEllipsoidFromRays.
// One view suffices. nullopt when no ray goes down to the ground in front of
// its camera or a camera is not above the ground.
std::optional<Ellipsoid> InitializeEllipsoidOnGround(
    const std::vector<const ObjectObservation*>& observations, const GroundPlane& ground,
    const EllipsoidInitOptions& options = {});

// Centroid and principal extents (2 standard deviations, clamped) of map
// points; nullopt with fewer than options.min_points.
std::optional<Ellipsoid> InitializeEllipsoidFromPoints(const std::vector<Eigen::Vector3d>& points,
                                                       const EllipsoidInitOptions& options = {});

struct EllipsoidRefineOptions {
  double sigma = 0.01;  // plane-unit noise of the Wasserstein residual (~2 px at f=200)
  // ... plus this share of the observed ellipse's size sqrt(a b), in
  // quadrature: outlines are wrong in proportion to their size (occlusion,
  // perspective of box-like objects seen close up), so without it the few
  // closest views dominate the fit.
  double relative_sigma = 0.1;
  double huber_scale = 3.0;  // robust loss threshold, in units of sigma
  // The centre term w_c |c - c_points|^2 (1/m^2) with
  // w_c = min(centre_weight_per_observation * n_observations, max_centre_weight).
  double centre_weight_per_observation = 0.2;
  double max_centre_weight = 50.0;
  // Weak prior against needle/pancake collapse: sqrt(w * n) (log a_k - mean log a)
  // per axis. Views from one side leave the depth extent free, and outlines
  // of partly occluded objects push it to the bound without it.
  // 0.5 since the full-run measurements (docs/objects.md): most objects are
  // seen from one side, and a weaker prior lets the depth extent run off.
  double shape_prior_weight = 0.5;
  // The shape prior's target: the class's typical aspect, the log of its
  // vertical semi-axis over the geometric mean of the horizontal two (0 =
  // round; a street lamp's 3.0, a car's -0.64), along `up` (world frame,
  // unit). Each axis is pulled towards the share of that target its
  // alignment with `up` gives it, so the prior follows the ellipsoid's
  // rotation. Thin objects (poles, sign plates) are seen from the road from
  // one side: their depth extent is free but for this prior, and a round
  // target makes it 2-3 times the truth. Unset `up` = round.
  double shape_prior_log_aspect = 0.0;
  // ... and the log of the longer horizontal semi-axis over the shorter
  // (>= 0; a car's 0.92, a sign plate's 1.95), which of the two is the
  // longer left to the outlines.
  double shape_prior_log_horizontal_aspect = 0.0;
  std::optional<Eigen::Vector3d> up;
  // Class size prior: the geometric mean of the semi-axes is log-normal
  // about `size_prior_m` with spread `size_prior_log_sigma`, the residual
  // sqrt(w) (mean log a - log size_prior_m) / log_sigma with
  // w = max(1, size_prior_weight_per_observation * n). An object's outlines
  // fix its angular size well and its depth poorly when it is seen along
  // nearly one direction (far ahead); their biases (far outlines shrink
  // faster than 1/depth) then place it too near and too small, and what a
  // car or a bench measures is known. 0 = no prior (ObjectMapper sets it
  // per label, see ObjectMapperOptions::size_priors).
  double size_prior_m = 0.0;
  double size_prior_log_sigma = 0.3;
  double size_prior_weight_per_observation = 0.2;
  // Ground support: an object standing on the ground has its lowest point on
  // it. With `ground` set, the residual sqrt(w) LowestPointHeight / ground_sigma_m
  // with w = max(1, ground_weight_per_observation * n). The contact with the
  // ground fixes the depth of objects seen along nearly one direction (far
  // ahead), whose looming is biased (far outlines lose their thin parts and
  // shrink faster than 1/depth), and their vertical extent where the lower
  // part of the outlines is cut by occluders. ObjectMapper sets it per
  // object for the labels that stand on the ground (see ObjectMapperOptions).
  std::optional<GroundPlane> ground;
  double ground_sigma_m = 0.1;
  double ground_weight_per_observation = 0.2;
  // Keep the ellipsoid upright (yaw only about world z), for gravity-aligned maps.
  bool gravity_aligned = false;
  int max_iterations = 15;
  double min_semi_axis_m = 0.04;  // the log-parametrized axes are bounded to [min, max]
  double max_semi_axis_m = 30.0;

  // Throws InputError naming the field that is out of range.
  void Check() const;
};

struct EllipsoidRefineSummary {
  int residuals = 0;          // observations used
  double initial_cost = 0.0;  // Ceres cost
  double final_cost = 0.0;
  double rms_wasserstein = 0.0;  // sqrt(mean W2) over observations after, plane units
  double relative_rms = 0.0;     // sqrt(mean W2 / size^2), size = sqrt(a b) of the observed ellipse
  double relative_median = 0.0;  // sqrt(median W2 / size^2) over the same observations
  int iterations = 0;
  bool converged = false;
};

// The 5-D residual whose squared norm is W2_frobenius(predicted, observed) /
// sigma^2: [mean difference (2), sqrt-covariance difference (xx, yy,
// sqrt(2) xy)]. Parameters: centre (3), angle-axis world_from_object (3),
// log semi-axes (3). False when the ellipsoid is not in front of the plane.
// `jacobian` (5x9 row-major, nullable) is d(residual)/d(centre, angle-axis,
// log axes), in closed form, as the optimizer uses it.
bool EvaluateWassersteinResidual(const ObjectObservation& observation, double sigma,
                                 const double* center, const double* angle_axis,
                                 const double* log_axes, double* residual, double* jacobian);

// The ground-support residual `scale` * LowestPointHeight at the parameters
// (as EvaluateWassersteinResidual); `jacobian` (9, nullable) by automatic
// differentiation, as the optimizer uses it.
void EvaluateGroundResidual(const GroundPlane& ground, double scale, const double* center,
                            const double* angle_axis, const double* log_axes, double* residual,
                            double* jacobian);

// The aspect-prior residual (3) at angle-axis world_from_object and log
// semi-axes, towards vertical-over-horizontal `log_aspect` and long-over-
// short horizontal `log_horizontal_aspect` along `up` (see
// EllipsoidRefineOptions::shape_prior_log_aspect), scaled by sqrt_weight;
// `jacobian` (3x6 row-major, nullable) by automatic differentiation.
void EvaluateAspectPriorResidual(const Eigen::Vector3d& up, double log_aspect,
                                 double log_horizontal_aspect, double sqrt_weight,
                                 const double* angle_axis, const double* log_axes, double* residual,
                                 double* jacobian);

// Refines `ellipsoid` over the observations (truncated ones are skipped)
// plus the centre term towards `point_centroid` when given.
EllipsoidRefineSummary RefineEllipsoid(const std::vector<const ObjectObservation*>& observations,
                                       const std::optional<Eigen::Vector3d>& point_centroid,
                                       const EllipsoidRefineOptions& options, Ellipsoid* ellipsoid);

// The covariance (world, m^2) of the centre of `ellipsoid` under the
// refinement's model (the same residuals, noise, robust weights and priors
// as RefineEllipsoid with these arguments): the inverse of the Gauss-Newton
// information J^T J at `ellipsoid`, marginalized over the rotation and the
// semi-axes. What it measures is how well the views' geometry fixes the
// centre (parallax, the outlines' sizes); biases of the outlines
// themselves (occlusion) are not in it. nullopt when no observation is
// usable or the centre is unconstrained in some direction (its information
// there below 1e-12 of the largest).
std::optional<Eigen::Matrix3d> CentreCovariance(
    const std::vector<const ObjectObservation*>& observations,
    const std::optional<Eigen::Vector3d>& point_centroid, const EllipsoidRefineOptions& options,
    const Ellipsoid& ellipsoid);

// The standard deviation along the worst-fixed direction of a covariance:
// the square root of its largest eigenvalue (0 for none positive).
double LargestSigma(const Eigen::Matrix3d& covariance);

// Sum of W2_frobenius over the observations at `ellipsoid` (observations
// whose prediction fails count `failure_cost` each).
double TotalWasserstein(const std::vector<const ObjectObservation*>& observations,
                        const Ellipsoid& ellipsoid, double failure_cost = 1.0);

// The fit errors relative to the outlines' sizes, sqrt(W2_frobenius /
// size^2) per observation with size = sqrt(a b) of the observed ellipse
// (failed predictions count `failure_cost` as W2 / size^2), as their root
// mean square and their (upper) median, in which an error that is not a
// number counts as the largest. The median says how well the ellipsoid
// explains most outlines however badly it explains a few (outlines a few
// pixels across, whose small size magnifies their error), which the root
// mean square lets dominate.
struct RelativeWassersteinFit {
  double rms = 0.0;
  double median = 0.0;
};
RelativeWassersteinFit RelativeWassersteinErrors(
    const std::vector<const ObjectObservation*>& observations, const Ellipsoid& ellipsoid,
    double failure_cost = 1.0);
// One observation's W2 / size^2 (its square root is the relative error);
// `failure_cost` when the ellipsoid does not project onto its plane.
double RelativeWasserstein2(const ObjectObservation& observation, const Ellipsoid& ellipsoid,
                            double failure_cost = 1.0);

// The residual noise of one observation: sqrt(sigma^2 + (relative_sigma size)^2).
double ObservationSigma(const ObjectObservation& observation,
                        const EllipsoidRefineOptions& options);

// The closest upright ellipsoid (one axis along world z, yaw only).
Ellipsoid MakeUpright(const Ellipsoid& ellipsoid);

}  // namespace mcoo::objects
