#pragma once

#include <cstdint>
#include <optional>
#include <vector>

#include <Eigen/Core>

namespace mcoo::objects {

// 2-D ellipses, their Gaussian form and the distances between them, on a
// normalized image plane (units: tangent of the angle off the plane's axis).
// See docs/objects.md for the conventions.

// An ellipse {x : (x - center)^T M^-1 (x - center) <= 1} with
// M = R(angle) diag(a^2, b^2) R(angle)^T.
struct Ellipse2d {
  Eigen::Vector2d center = Eigen::Vector2d::Zero();
  Eigen::Vector2d semi_axes = Eigen::Vector2d::Ones();  // a (along `angle`), b; both > 0
  double angle = 0.0;                                   // of the first axis from +x, radians

  double Area() const;
  // The shape matrix M above (symmetric positive definite).
  Eigen::Matrix2d ShapeMatrix() const;
  // `count` boundary points, counter-clockwise, scaled so that the polygon
  // has exactly the ellipse's area (the chords' area deficit is spread
  // evenly), which keeps polygon IoU unbiased.
  std::vector<Eigen::Vector2d> Polygon(int count = 256) const;
  // True when `point` lies inside or on the ellipse.
  bool Contains(const Eigen::Vector2d& point) const;
};

// A 2-D Gaussian. The Gaussian of an ellipse has the ellipse's centre as mean
// and the shape matrix as covariance (the semi-axes are the standard
// deviations), the convention of Gaussian-Wasserstein box losses.
struct Gaussian2d {
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  Eigen::Matrix2d covariance = Eigen::Matrix2d::Identity();
};

Gaussian2d EllipseToGaussian(const Ellipse2d& ellipse);
// nullopt when the covariance is not symmetric positive definite or not finite.
std::optional<Ellipse2d> GaussianToEllipse(const Gaussian2d& gaussian);

// The dual conic of an ellipse, C* = H diag(a^2, b^2, -1) H^T with
// H = [R c; 0 1], normalized so that C*(2,2) = -1.
Eigen::Matrix3d EllipseToDualConic(const Ellipse2d& ellipse);
// The ellipse of a dual conic (any non-zero scale). nullopt when it is not a
// real ellipse (C*(2,2) of the wrong sign, the shape not positive definite).
std::optional<Ellipse2d> DualConicToEllipse(const Eigen::Matrix3d& dual_conic);
std::optional<Gaussian2d> DualConicToGaussian(const Eigen::Matrix3d& dual_conic);

// Principal square root of a 2x2 symmetric positive semi-definite matrix, in
// closed form: (S + sqrt(det S) I) / sqrt(tr S + 2 sqrt(det S)).
Eigen::Matrix2d SqrtSpd2(const Eigen::Matrix2d& matrix);

// The squared 2-Wasserstein distance between two Gaussians, exact:
// |m1 - m2|^2 + tr(S1 + S2 - 2 (S1^1/2 S2 S1^1/2)^1/2).
double Wasserstein2Squared(const Gaussian2d& first, const Gaussian2d& second);
// The form the landmark residual uses: |m1 - m2|^2 + |S1^1/2 - S2^1/2|_F^2.
// Equal to the exact distance when the covariances commute (axis-aligned or
// equally oriented ellipses, circles) and an upper bound otherwise; it is a
// sum of squares, which is what a least-squares solver needs.
double Wasserstein2SquaredFrobenius(const Gaussian2d& first, const Gaussian2d& second);

// Area of intersection over area of union, from polygon clipping of the two
// ellipses' area-preserving `vertices`-gons (relative error below 1e-4 at
// the default 256).
double EllipseIoU(const Ellipse2d& first, const Ellipse2d& second, int vertices = 256);

// The association score IoU(e1, e2) * exp(-sqrt(W2(e1, e2)) / scale), in [0, 1].
// `scale` is in the plane's units (> 0).
double WassersteinScore(const Ellipse2d& first, const Ellipse2d& second, double scale);

// Area of a simple polygon (positive when counter-clockwise).
double PolygonArea(const std::vector<Eigen::Vector2d>& polygon);
// The intersection of a polygon with a convex counter-clockwise polygon
// (Sutherland-Hodgman); empty when they do not overlap.
std::vector<Eigen::Vector2d> ClipPolygon(const std::vector<Eigen::Vector2d>& subject,
                                         const std::vector<Eigen::Vector2d>& convex_clip);

struct EllipseFitOptions {
  int ransac_iterations = 200;       // random minimal (6-point) samples tried
  double inlier_threshold = 0.03;    // Sampson distance bound, relative to the points' RMS radius
  double min_inlier_distance = 0.0;  // ... but at least this, in the points' units (noise floor)
  double min_inlier_ratio = 0.5;     // below this share of inliers the fit fails
  uint64_t seed = 7;                 // deterministic sampling
  int min_points = 6;                // fewer points fail

  // Throws InputError naming the field that is out of range.
  void Check() const;
};

struct EllipseFitResult {
  Ellipse2d ellipse;
  std::vector<int> inliers;  // indices into the input points
  double inlier_ratio = 0.0;
  double rms_distance = 0.0;  // approximate geometric distance of inliers, plane units
};

// Fits an ellipse to points of an outline, robust to outliers: RANSAC over
// 6-point direct least-squares fits (Fitzgibbon's ellipse-specific conic
// fit) scored by an approximate geometric distance (Sampson), then a refit
// on the inliers and one re-selection pass. The inlier threshold is
// relative to the size of the points' spread. nullopt when no ellipse has
// enough support.
std::optional<EllipseFitResult> FitEllipseRobust(const std::vector<Eigen::Vector2d>& points,
                                                 const EllipseFitOptions& options = {});

// The direct least-squares ellipse through all `points` (no outlier
// handling); nullopt for degenerate input.
std::optional<Ellipse2d> FitEllipseDirect(const std::vector<Eigen::Vector2d>& points);

}  // namespace mcoo::objects
