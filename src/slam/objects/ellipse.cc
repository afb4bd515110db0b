#include "slam/objects/ellipse.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>

#include <Eigen/Eigenvalues>
#include <Eigen/LU>

#include "graph/util/error.h"

namespace mcoo::objects {
namespace {

constexpr double kPi = 3.14159265358979323846;

Eigen::Matrix2d Rotation2(double angle) {
  const double c = std::cos(angle);
  const double s = std::sin(angle);
  Eigen::Matrix2d r;
  r << c, -s, s, c;
  return r;
}

// Conic coefficients [A B C D E F] of A x^2 + B xy + C y^2 + D x + E y + F = 0.
using Conic6 = Eigen::Matrix<double, 6, 1>;

std::optional<Ellipse2d> ConicToEllipse(const Conic6& conic) {
  const double a = conic[0], b = conic[1], c = conic[2], d = conic[3], e = conic[4], f = conic[5];
  const double discriminant = 4.0 * a * c - b * b;
  if (!(discriminant > 0.0) || !std::isfinite(discriminant)) return std::nullopt;
  Eigen::Matrix2d quadratic;
  quadratic << a, 0.5 * b, 0.5 * b, c;
  const Eigen::Vector2d center = quadratic.inverse() * Eigen::Vector2d(-0.5 * d, -0.5 * e);
  const double value_at_center = 0.5 * (d * center.x() + e * center.y()) + f;
  if (value_at_center == 0.0) return std::nullopt;
  // (x - c)^T quadratic (x - c) = -value_at_center, so M^-1 = quadratic / -value.
  const Eigen::Matrix2d inverse_shape = quadratic / -value_at_center;
  Gaussian2d gaussian;
  gaussian.mean = center;
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eig(inverse_shape);
  if (eig.eigenvalues()[0] <= 0.0) return std::nullopt;
  gaussian.covariance = eig.eigenvectors() * eig.eigenvalues().cwiseInverse().asDiagonal() *
                        eig.eigenvectors().transpose();
  return GaussianToEllipse(gaussian);
}

// Sampson (first-order geometric) distance of a point to a conic.
double SampsonDistance(const Conic6& conic, const Eigen::Vector2d& p) {
  const double x = p.x(), y = p.y();
  const double value = conic[0] * x * x + conic[1] * x * y + conic[2] * y * y + conic[3] * x +
                       conic[4] * y + conic[5];
  const double gx = 2.0 * conic[0] * x + conic[1] * y + conic[3];
  const double gy = conic[1] * x + 2.0 * conic[2] * y + conic[4];
  const double gradient = std::sqrt(gx * gx + gy * gy);
  if (gradient <= 0.0) return std::numeric_limits<double>::infinity();
  return std::abs(value) / gradient;
}

// Halir and Flusser's numerically stable form of Fitzgibbon's direct
// ellipse-specific least-squares fit, on points already normalized.
std::optional<Conic6> DirectConicFit(const std::vector<Eigen::Vector2d>& points,
                                     const std::vector<int>& subset) {
  const size_t n = subset.empty() ? points.size() : subset.size();
  if (n < 5) return std::nullopt;
  Eigen::Matrix3d s1 = Eigen::Matrix3d::Zero();
  Eigen::Matrix3d s2 = Eigen::Matrix3d::Zero();
  Eigen::Matrix3d s3 = Eigen::Matrix3d::Zero();
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector2d& p = subset.empty() ? points[i] : points[subset[i]];
    const Eigen::Vector3d d1(p.x() * p.x(), p.x() * p.y(), p.y() * p.y());
    const Eigen::Vector3d d2(p.x(), p.y(), 1.0);
    s1 += d1 * d1.transpose();
    s2 += d1 * d2.transpose();
    s3 += d2 * d2.transpose();
  }
  Eigen::FullPivLU<Eigen::Matrix3d> s3_lu(s3);
  if (!s3_lu.isInvertible()) return std::nullopt;
  const Eigen::Matrix3d t = -s3_lu.inverse() * s2.transpose();
  const Eigen::Matrix3d m = s1 + s2 * t;
  Eigen::Matrix3d reduced;
  reduced.row(0) = m.row(2) / 2.0;
  reduced.row(1) = -m.row(1);
  reduced.row(2) = m.row(0) / 2.0;
  Eigen::EigenSolver<Eigen::Matrix3d> eig(reduced);
  if (eig.info() != Eigen::Success) return std::nullopt;
  const Eigen::Matrix3cd vectors = eig.eigenvectors();
  int best = -1;
  double best_condition = 0.0;
  for (int k = 0; k < 3; ++k) {
    const Eigen::Vector3d v = vectors.col(k).real();
    const double condition = 4.0 * v[0] * v[2] - v[1] * v[1];
    if (condition > best_condition) {
      best_condition = condition;
      best = k;
    }
  }
  if (best < 0) return std::nullopt;
  const Eigen::Vector3d a1 = vectors.col(best).real();
  const Eigen::Vector3d a2 = t * a1;
  Conic6 conic;
  conic << a1, a2;
  if (!conic.allFinite()) return std::nullopt;
  return conic;
}

// Maps points to zero mean and unit RMS radius; `scale` and `offset` undo it.
std::vector<Eigen::Vector2d> Normalize(const std::vector<Eigen::Vector2d>& points,
                                       Eigen::Vector2d* offset, double* scale) {
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  for (const Eigen::Vector2d& p : points) mean += p;
  mean /= static_cast<double>(points.size());
  double spread = 0.0;
  for (const Eigen::Vector2d& p : points) spread += (p - mean).squaredNorm();
  spread = std::sqrt(spread / static_cast<double>(points.size()));
  *offset = mean;
  *scale = spread > 0.0 ? spread : 1.0;
  std::vector<Eigen::Vector2d> normalized;
  normalized.reserve(points.size());
  for (const Eigen::Vector2d& p : points) normalized.push_back((p - mean) / *scale);
  return normalized;
}

Ellipse2d Denormalize(const Ellipse2d& ellipse, const Eigen::Vector2d& offset, double scale) {
  Ellipse2d result = ellipse;
  result.center = ellipse.center * scale + offset;
  result.semi_axes = ellipse.semi_axes * scale;
  return result;
}

}  // namespace

double Ellipse2d::Area() const { return kPi * semi_axes.x() * semi_axes.y(); }

Eigen::Matrix2d Ellipse2d::ShapeMatrix() const {
  const Eigen::Matrix2d r = Rotation2(angle);
  return r * semi_axes.cwiseAbs2().asDiagonal() * r.transpose();
}

namespace {

// (cos, sin) of the vertex angles 2 pi k / count of a regular count-gon.
std::vector<Eigen::Vector2d> UnitCircleVertices(int count) {
  std::vector<Eigen::Vector2d> unit(static_cast<size_t>(count));
  for (int k = 0; k < count; ++k) {
    const double t = 2.0 * kPi * k / count;
    unit[static_cast<size_t>(k)] = Eigen::Vector2d(std::cos(t), std::sin(t));
  }
  return unit;
}

}  // namespace

std::vector<Eigen::Vector2d> Ellipse2d::Polygon(int count) const {
  count = std::max(count, 3);
  // An inscribed regular n-gon covers (n/2) sin(2 pi/n) of the unit disc's pi.
  const double area_scale =
      std::sqrt(kPi / (0.5 * count * std::sin(2.0 * kPi / static_cast<double>(count))));
  const Eigen::Matrix2d r = Rotation2(angle);
  // The vertex angles of the last count this thread asked for: the IoUs of
  // a run all use one count.
  thread_local std::vector<Eigen::Vector2d> unit;
  if (unit.size() != static_cast<size_t>(count)) unit = UnitCircleVertices(count);
  std::vector<Eigen::Vector2d> polygon;
  polygon.reserve(static_cast<size_t>(count));
  for (const Eigen::Vector2d& u : unit) {
    const Eigen::Vector2d local(area_scale * semi_axes.x() * u.x(),
                                area_scale * semi_axes.y() * u.y());
    polygon.push_back(center + r * local);
  }
  return polygon;
}

bool Ellipse2d::Contains(const Eigen::Vector2d& point) const {
  const Eigen::Vector2d local = Rotation2(-angle) * (point - center);
  const double u = local.x() / semi_axes.x();
  const double v = local.y() / semi_axes.y();
  return u * u + v * v <= 1.0;
}

Gaussian2d EllipseToGaussian(const Ellipse2d& ellipse) {
  Gaussian2d gaussian;
  gaussian.mean = ellipse.center;
  gaussian.covariance = ellipse.ShapeMatrix();
  return gaussian;
}

std::optional<Ellipse2d> GaussianToEllipse(const Gaussian2d& gaussian) {
  const Eigen::Matrix2d& s = gaussian.covariance;
  if (!s.allFinite() || !gaussian.mean.allFinite()) return std::nullopt;
  if (std::abs(s(0, 1) - s(1, 0)) > 1e-9 * (std::abs(s(0, 0)) + std::abs(s(1, 1)))) {
    return std::nullopt;
  }
  const Eigen::Matrix2d symmetric = 0.5 * (s + s.transpose());
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eig(symmetric);
  if (!(eig.eigenvalues()[0] > 0.0)) return std::nullopt;
  Ellipse2d ellipse;
  ellipse.center = gaussian.mean;
  // Eigen sorts ascending: put the larger axis first.
  ellipse.semi_axes =
      Eigen::Vector2d(std::sqrt(eig.eigenvalues()[1]), std::sqrt(eig.eigenvalues()[0]));
  const Eigen::Vector2d major = eig.eigenvectors().col(1);
  double angle = std::atan2(major.y(), major.x());
  // An axis has no direction: keep the angle in (-pi/2, pi/2].
  if (angle > kPi / 2) angle -= kPi;
  if (angle <= -kPi / 2) angle += kPi;
  ellipse.angle = angle;
  return ellipse;
}

Eigen::Matrix3d EllipseToDualConic(const Ellipse2d& ellipse) {
  const Eigen::Matrix2d m = ellipse.ShapeMatrix();
  const Eigen::Vector2d& c = ellipse.center;
  Eigen::Matrix3d dual = Eigen::Matrix3d::Zero();
  dual.topLeftCorner<2, 2>() = m - c * c.transpose();
  dual.topRightCorner<2, 1>() = -c;
  dual.bottomLeftCorner<1, 2>() = -c.transpose();
  dual(2, 2) = -1.0;
  return dual;
}

std::optional<Gaussian2d> DualConicToGaussian(const Eigen::Matrix3d& dual_conic) {
  // Any non-zero scale: dividing by -C*(2,2) gives the normalized form.
  if (!dual_conic.allFinite() || dual_conic(2, 2) == 0.0) return std::nullopt;
  Eigen::Matrix3d c = dual_conic / -dual_conic(2, 2);
  c = 0.5 * (c + c.transpose()).eval();
  Gaussian2d gaussian;
  gaussian.mean = -c.topRightCorner<2, 1>();
  gaussian.covariance = c.topLeftCorner<2, 2>() + gaussian.mean * gaussian.mean.transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eig(gaussian.covariance);
  if (!(eig.eigenvalues()[0] > 0.0)) return std::nullopt;
  return gaussian;
}

std::optional<Ellipse2d> DualConicToEllipse(const Eigen::Matrix3d& dual_conic) {
  const std::optional<Gaussian2d> gaussian = DualConicToGaussian(dual_conic);
  if (!gaussian) return std::nullopt;
  return GaussianToEllipse(*gaussian);
}

Eigen::Matrix2d SqrtSpd2(const Eigen::Matrix2d& matrix) {
  const double det = std::max(0.0, matrix.determinant());
  const double s = std::sqrt(det);
  const double t = std::sqrt(std::max(0.0, matrix.trace() + 2.0 * s));
  if (t <= 0.0) return Eigen::Matrix2d::Zero();
  return (matrix + s * Eigen::Matrix2d::Identity()) / t;
}

double Wasserstein2Squared(const Gaussian2d& first, const Gaussian2d& second) {
  const Eigen::Matrix2d& s1 = first.covariance;
  const Eigen::Matrix2d& s2 = second.covariance;
  // For 2x2 SPD X: tr(X^1/2) = sqrt(tr X + 2 sqrt(det X)); here
  // X = S1^1/2 S2 S1^1/2 with tr X = tr(S1 S2) and det X = det S1 det S2.
  const double det = std::max(0.0, s1.determinant() * s2.determinant());
  const double cross = std::sqrt(std::max(0.0, (s1 * s2).trace() + 2.0 * std::sqrt(det)));
  const double bures = std::max(0.0, s1.trace() + s2.trace() - 2.0 * cross);
  return (first.mean - second.mean).squaredNorm() + bures;
}

double Wasserstein2SquaredFrobenius(const Gaussian2d& first, const Gaussian2d& second) {
  return (first.mean - second.mean).squaredNorm() +
         (SqrtSpd2(first.covariance) - SqrtSpd2(second.covariance)).squaredNorm();
}

double PolygonArea(const std::vector<Eigen::Vector2d>& polygon) {
  double twice = 0.0;
  for (size_t i = 0, n = polygon.size(); i < n; ++i) {
    const Eigen::Vector2d& a = polygon[i];
    const Eigen::Vector2d& b = polygon[(i + 1) % n];
    twice += a.x() * b.y() - a.y() * b.x();
  }
  return 0.5 * twice;
}

std::vector<Eigen::Vector2d> ClipPolygon(const std::vector<Eigen::Vector2d>& subject,
                                         const std::vector<Eigen::Vector2d>& convex_clip) {
  std::vector<Eigen::Vector2d> output = subject;
  std::vector<Eigen::Vector2d> input;
  std::vector<double> sides;
  const size_t m = convex_clip.size();
  for (size_t e = 0; e < m && !output.empty(); ++e) {
    const Eigen::Vector2d& a = convex_clip[e];
    const Eigen::Vector2d& b = convex_clip[e + 1 == m ? 0 : e + 1];
    const Eigen::Vector2d edge = b - a;
    // Inside = left of the edge (counter-clockwise clip polygon).
    const size_t n = output.size();
    sides.resize(n);
    bool all_inside = true;
    for (size_t i = 0; i < n; ++i) {
      const Eigen::Vector2d& p = output[i];
      sides[i] = edge.x() * (p.y() - a.y()) - edge.y() * (p.x() - a.x());
      all_inside = all_inside && sides[i] >= 0.0;
    }
    if (all_inside) continue;  // the polygon stays as it is
    input.swap(output);
    output.clear();
    for (size_t i = 0; i < n; ++i) {
      const size_t before = i == 0 ? n - 1 : i - 1;
      const Eigen::Vector2d& current = input[i];
      const Eigen::Vector2d& previous = input[before];
      const double s_current = sides[i];
      const double s_previous = sides[before];
      if (s_current >= 0.0) {
        if (s_previous < 0.0) {
          const double t = s_previous / (s_previous - s_current);
          output.push_back(previous + t * (current - previous));
        }
        output.push_back(current);
      } else if (s_previous >= 0.0) {
        const double t = s_previous / (s_previous - s_current);
        output.push_back(previous + t * (current - previous));
      }
    }
  }
  return output;
}

double EllipseIoU(const Ellipse2d& first, const Ellipse2d& second, int vertices) {
  const double area1 = first.Area();
  const double area2 = second.Area();
  if (!(area1 > 0.0) || !(area2 > 0.0)) return 0.0;
  // Far apart: no overlap, skip the clipping.
  const double reach = first.semi_axes.maxCoeff() + second.semi_axes.maxCoeff();
  if ((first.center - second.center).norm() >= reach) return 0.0;
  const std::vector<Eigen::Vector2d> p1 = first.Polygon(vertices);
  const std::vector<Eigen::Vector2d> p2 = second.Polygon(vertices);
  const double intersection = std::max(0.0, PolygonArea(ClipPolygon(p1, p2)));
  const double iou = intersection / (area1 + area2 - intersection);
  return std::clamp(iou, 0.0, 1.0);
}

double WassersteinScore(const Ellipse2d& first, const Ellipse2d& second, double scale) {
  const double iou = EllipseIoU(first, second);
  if (iou <= 0.0) return 0.0;
  const double w2 = Wasserstein2Squared(EllipseToGaussian(first), EllipseToGaussian(second));
  return iou * std::exp(-std::sqrt(w2) / scale);
}

void EllipseFitOptions::Check() const {
  if (ransac_iterations < 0 || ransac_iterations > 100000) {
    ThrowInputError("ellipse_fit.ransac_iterations", "must be in [0, 100000]");
  }
  if (!(inlier_threshold > 0.0 && inlier_threshold < 1.0)) {
    ThrowInputError("ellipse_fit.inlier_threshold", "must be in (0, 1)");
  }
  if (!(min_inlier_ratio > 0.0 && min_inlier_ratio <= 1.0)) {
    ThrowInputError("ellipse_fit.min_inlier_ratio", "must be in (0, 1]");
  }
  if (min_points < 6) ThrowInputError("ellipse_fit.min_points", "must be at least 6");
  if (!(min_inlier_distance >= 0.0)) {
    ThrowInputError("ellipse_fit.min_inlier_distance", "must be >= 0");
  }
}

std::optional<Ellipse2d> FitEllipseDirect(const std::vector<Eigen::Vector2d>& points) {
  if (points.size() < 5) return std::nullopt;
  Eigen::Vector2d offset;
  double scale = 1.0;
  const std::vector<Eigen::Vector2d> normalized = Normalize(points, &offset, &scale);
  const std::optional<Conic6> conic = DirectConicFit(normalized, {});
  if (!conic) return std::nullopt;
  const std::optional<Ellipse2d> ellipse = ConicToEllipse(*conic);
  if (!ellipse) return std::nullopt;
  return Denormalize(*ellipse, offset, scale);
}

std::optional<EllipseFitResult> FitEllipseRobust(const std::vector<Eigen::Vector2d>& points,
                                                 const EllipseFitOptions& options) {
  const int n = static_cast<int>(points.size());
  if (n < options.min_points) return std::nullopt;
  Eigen::Vector2d offset;
  double scale = 1.0;
  const std::vector<Eigen::Vector2d> normalized = Normalize(points, &offset, &scale);
  // Normalized points have unit RMS radius, so the threshold is relative.
  const double threshold = std::max(options.inlier_threshold, options.min_inlier_distance / scale);

  // MSAC: minimize the sum of truncated squared distances.
  auto evaluate = [&](const Conic6& conic, std::vector<int>* inliers) {
    double cost = 0.0;
    if (inliers != nullptr) inliers->clear();
    for (int i = 0; i < n; ++i) {
      const double d = SampsonDistance(conic, normalized[i]);
      if (d < threshold) {
        cost += d * d;
        if (inliers != nullptr) inliers->push_back(i);
      } else {
        cost += threshold * threshold;
      }
    }
    return cost;
  };

  std::optional<Conic6> best;
  double best_cost = std::numeric_limits<double>::infinity();
  // The fit through every point competes too (wins when there are no outliers).
  if (const std::optional<Conic6> all = DirectConicFit(normalized, {})) {
    if (ConicToEllipse(*all)) {
      best = all;
      best_cost = evaluate(*all, nullptr);
    }
  }
  std::mt19937_64 rng(options.seed);
  std::uniform_int_distribution<int> pick(0, n - 1);
  std::vector<int> sample(6);
  for (int iteration = 0; iteration < options.ransac_iterations; ++iteration) {
    for (size_t k = 0; k < sample.size(); ++k) {
      int index = 0;
      do {
        index = pick(rng);
      } while (std::find(sample.begin(), sample.begin() + static_cast<long>(k), index) !=
               sample.begin() + static_cast<long>(k));
      sample[k] = index;
    }
    const std::optional<Conic6> conic = DirectConicFit(normalized, sample);
    if (!conic || !ConicToEllipse(*conic)) continue;
    const double cost = evaluate(*conic, nullptr);
    if (cost < best_cost) {
      best_cost = cost;
      best = conic;
    }
  }
  if (!best) return std::nullopt;

  // Refit on the inliers, twice (the refit moves the inlier set).
  std::vector<int> inliers;
  evaluate(*best, &inliers);
  for (int pass = 0; pass < 2; ++pass) {
    if (static_cast<int>(inliers.size()) < 6) break;
    const std::optional<Conic6> refit = DirectConicFit(normalized, inliers);
    if (!refit || !ConicToEllipse(*refit)) break;
    std::vector<int> refit_inliers;
    evaluate(*refit, &refit_inliers);
    if (refit_inliers.size() < inliers.size()) break;
    best = refit;
    inliers = std::move(refit_inliers);
  }
  const double ratio = static_cast<double>(inliers.size()) / n;
  if (ratio < options.min_inlier_ratio) return std::nullopt;
  const std::optional<Ellipse2d> ellipse = ConicToEllipse(*best);
  if (!ellipse) return std::nullopt;
  EllipseFitResult result;
  result.ellipse = Denormalize(*ellipse, offset, scale);
  double sum = 0.0;
  for (const int i : inliers) sum += std::pow(SampsonDistance(*best, normalized[i]), 2);
  result.rms_distance = inliers.empty() ? 0.0 : std::sqrt(sum / inliers.size()) * scale;
  result.inliers = std::move(inliers);
  result.inlier_ratio = ratio;
  return result;
}

}  // namespace mcoo::objects
