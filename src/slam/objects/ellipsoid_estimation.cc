#include "slam/objects/ellipsoid_estimation.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>

#include <ceres/autodiff_cost_function.h>
#include <ceres/crs_matrix.h>
#include <ceres/jet.h>
#include <ceres/loss_function.h>
#include <ceres/manifold.h>
#include <ceres/problem.h>
#include <ceres/rotation.h>
#include <ceres/sized_cost_function.h>
#include <ceres/solver.h>
#include <Eigen/Eigenvalues>
#include <Eigen/SVD>

#include "graph/geometry/rigid3.h"
#include "graph/util/error.h"

namespace mcoo::objects {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kSqrt2 = 1.41421356237309504880;

// The Wasserstein residual of one observation from the ellipsoid's centre
// c and shape A = M diag(axes^2) M^T in the plane frame (M: plane from
// object), given as A's upper triangle [A00 A01 A02 A11 A12 A22];
// templated for Ceres' Jets. In the plane frame P = [I|0] and the dual
// conic is C* = A - c c^T.
struct PlaneMoments {
  Eigen::Vector2d observed_mean;
  Eigen::Matrix2d observed_sqrt;
  double inverse_sigma = 1.0;

  template <typename T>
  bool operator()(const T* c, const T* a, T* residual) const {
    const T d00 = a[0] - c[0] * c[0];
    const T d01 = a[1] - c[0] * c[1];
    const T d02 = a[2] - c[0] * c[2];
    const T d11 = a[3] - c[1] * c[1];
    const T d12 = a[4] - c[1] * c[2];
    const T denominator = c[2] * c[2] - a[5];  // -C*_22
    if (!(denominator > T(0.0)) || !(c[2] > T(0.0))) return false;
    const T inverse = T(1.0) / denominator;
    const T m0 = -d02 * inverse;
    const T m1 = -d12 * inverse;
    const T k00 = d00 * inverse + m0 * m0;
    const T k01 = d01 * inverse + m0 * m1;
    const T k11 = d11 * inverse + m1 * m1;
    const T det = k00 * k11 - k01 * k01;
    if (!(det > T(0.0))) return false;
    // The square root of the 2x2 covariance K: (K + s I) / t with s =
    // sqrt(det K), t = sqrt(trace K + 2 s).
    const T s = sqrt(det);
    const T scale = T(inverse_sigma) / sqrt(k00 + k11 + T(2.0) * s);
    const T inv_sigma(inverse_sigma);
    residual[0] = (m0 - T(observed_mean[0])) * inv_sigma;
    residual[1] = (m1 - T(observed_mean[1])) * inv_sigma;
    residual[2] = (k00 + s) * scale - T(observed_sqrt(0, 0) * inverse_sigma);
    residual[3] = (k11 + s) * scale - T(observed_sqrt(1, 1) * inverse_sigma);
    residual[4] = T(kSqrt2) * (k01 * scale - T(observed_sqrt(0, 1) * inverse_sigma));
    return true;
  }
};

// The Wasserstein residual of one observation (EvaluateWassersteinResidual)
// with its Jacobian in closed form up to the plane-frame moments: with
// M = R_p R, dA/dl_k = 2 a_k^2 m_k m_k^T; a rotation step dw turns the
// ellipsoid by u = R_p J_l(w) dw in the plane frame, dA = [u]x A - A [u]x;
// dc/dcentre = R_p. The moments' own derivatives (PlaneMoments) come from
// 9-D Jets over (c, A), a few dozen operations, instead of Jets through
// the whole chain (the rotation and the matrix products dominated the
// object stage's time).
class WassersteinCostFunction final : public ceres::SizedCostFunction<5, 3, 3, 3> {
 public:
  WassersteinCostFunction(const ObjectObservation& observation, double sigma)
      : plane_rotation_(observation.plane.plane_from_world.rotation.toRotationMatrix()),
        plane_translation_(observation.plane.plane_from_world.translation) {
    moments_.observed_mean = observation.gaussian.mean;
    moments_.observed_sqrt = SqrtSpd2(observation.gaussian.covariance);
    moments_.inverse_sigma = 1.0 / sigma;
  }

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override {
    const double* center = parameters[0];
    const double* angle_axis = parameters[1];
    const double* log_axes = parameters[2];
    double rotation_data[9];
    ceres::AngleAxisToRotationMatrix(angle_axis, rotation_data);  // column-major
    const Eigen::Map<const Eigen::Matrix3d> world_from_object(rotation_data);
    const Eigen::Matrix3d plane_from_object = plane_rotation_ * world_from_object;
    const Eigen::Vector3d squared_axes(std::exp(2.0 * log_axes[0]), std::exp(2.0 * log_axes[1]),
                                       std::exp(2.0 * log_axes[2]));
    const Eigen::Matrix3d shape =
        plane_from_object * squared_axes.asDiagonal() * plane_from_object.transpose();
    const Eigen::Vector3d c =
        plane_rotation_ * Eigen::Map<const Eigen::Vector3d>(center) + plane_translation_;
    const double a[6] = {shape(0, 0), shape(0, 1), shape(0, 2),
                         shape(1, 1), shape(1, 2), shape(2, 2)};
    if (jacobians == nullptr) return moments_(c.data(), a, residuals);

    using Jet = ceres::Jet<double, 9>;
    Jet c_jet[3];
    Jet a_jet[6];
    for (int k = 0; k < 3; ++k) c_jet[k] = Jet(c[k], k);
    for (int k = 0; k < 6; ++k) a_jet[k] = Jet(a[k], 3 + k);
    Jet residual_jet[5];
    if (!moments_(c_jet, a_jet, residual_jet)) return false;
    Eigen::Matrix<double, 5, 3> by_c;
    Eigen::Matrix<double, 5, 6> by_a;
    for (int r = 0; r < 5; ++r) {
      residuals[r] = residual_jet[r].a;
      by_c.row(r) = residual_jet[r].v.head<3>().transpose();
      by_a.row(r) = residual_jet[r].v.tail<6>().transpose();
    }
    const auto upper = [](const Eigen::Matrix3d& m) {
      Eigen::Matrix<double, 6, 1> v;
      v << m(0, 0), m(0, 1), m(0, 2), m(1, 1), m(1, 2), m(2, 2);
      return v;
    };
    using Block = Eigen::Map<Eigen::Matrix<double, 5, 3, Eigen::RowMajor>>;
    if (jacobians[0] != nullptr) Block{jacobians[0]} = by_c * plane_rotation_;
    if (jacobians[1] != nullptr) {
      const Eigen::Matrix3d turns =
          plane_rotation_ * LeftJacobianSo3(Eigen::Map<const Eigen::Vector3d>(angle_axis));
      Block block(jacobians[1]);
      for (int k = 0; k < 3; ++k) {
        // [u]x A; dA = that plus its transpose.
        const Eigen::Matrix3d turned = Skew(turns.col(k)) * shape;
        block.col(k) = by_a * upper(turned + turned.transpose());
      }
    }
    if (jacobians[2] != nullptr) {
      Block block(jacobians[2]);
      for (int k = 0; k < 3; ++k) {
        const Eigen::Vector3d m = plane_from_object.col(k);
        block.col(k) = by_a * upper(2.0 * squared_axes[k] * m * m.transpose());
      }
    }
    return true;
  }

 private:
  Eigen::Matrix3d plane_rotation_;
  Eigen::Vector3d plane_translation_;
  PlaneMoments moments_;
};

struct CentreCost {
  Eigen::Vector3d target;
  double sqrt_weight = 1.0;
  template <typename T>
  bool operator()(const T* center, T* residual) const {
    for (int k = 0; k < 3; ++k) residual[k] = T(sqrt_weight) * (center[k] - T(target[k]));
    return true;
  }
};

struct ShapePriorCost {
  double sqrt_weight = 1.0;
  template <typename T>
  bool operator()(const T* log_axes, T* residual) const {
    const T mean = (log_axes[0] + log_axes[1] + log_axes[2]) / T(3.0);
    for (int k = 0; k < 3; ++k) residual[k] = T(sqrt_weight) * (log_axes[k] - mean);
    return true;
  }
};

// The shape prior towards a class aspect along `up`: axis k's deviation
// from the mean log axis is pulled to t_v (u_k^2 - 1/3) + s_k t_h / 2
// (1 - u_k^2), u_k the up component of that axis (sum u_k^2 = 1), s_k +1
// for the longer of the two most horizontal axes, -1 for the shorter and 0
// for the vertical. For an upright ellipsoid that is (-t_v/3 + t_h/2,
// -t_v/3 - t_h/2, 2 t_v/3): vertical over horizontal mean t_v, long over
// short horizontal t_h (which horizontal axis is the long one the
// outlines decide). At t_v = t_h = 0 it is ShapePriorCost.
struct AspectPriorCost {
  Eigen::Vector3d up;
  double log_aspect = 0.0;             // t_v
  double log_horizontal_aspect = 0.0;  // t_h
  double sqrt_weight = 1.0;
  template <typename T>
  bool operator()(const T* angle_axis, const T* log_axes, T* residual) const {
    const T world_up[3] = {T(up.x()), T(up.y()), T(up.z())};
    const T object_from_world[3] = {-angle_axis[0], -angle_axis[1], -angle_axis[2]};
    T u[3];
    ceres::AngleAxisRotatePoint(object_from_world, world_up, u);
    int vertical = 0;
    for (int k = 1; k < 3; ++k) {
      if (u[k] * u[k] > u[vertical] * u[vertical]) vertical = k;
    }
    const int first = vertical == 0 ? 1 : 0;
    const int second = vertical == 2 ? 1 : 2;
    const int longer = log_axes[first] >= log_axes[second] ? first : second;
    const T mean = (log_axes[0] + log_axes[1] + log_axes[2]) / T(3.0);
    for (int k = 0; k < 3; ++k) {
      const double side = k == vertical ? 0.0 : (k == longer ? 0.5 : -0.5);
      const T target = T(log_aspect) * (u[k] * u[k] - T(1.0 / 3.0)) +
                       T(side * log_horizontal_aspect) * (T(1.0) - u[k] * u[k]);
      residual[k] = T(sqrt_weight) * (log_axes[k] - mean - target);
    }
    return true;
  }
};

struct SizePriorCost {
  double log_size = 0.0;
  double scale = 1.0;  // sqrt(weight) / log_sigma
  template <typename T>
  bool operator()(const T* log_axes, T* residual) const {
    residual[0] = T(scale) * ((log_axes[0] + log_axes[1] + log_axes[2]) / T(3.0) - T(log_size));
    return true;
  }
};

// sqrt(w) / sigma times the height of the ellipsoid's lowest point above the ground.
struct GroundCost {
  Eigen::Vector3d normal;
  double offset = 0.0;
  double scale = 1.0;
  template <typename T>
  bool operator()(const T* center, const T* angle_axis, const T* log_axes, T* residual) const {
    const T up[3] = {T(normal.x()), T(normal.y()), T(normal.z())};
    const T object_from_world[3] = {-angle_axis[0], -angle_axis[1], -angle_axis[2]};
    T up_object[3];
    ceres::AngleAxisRotatePoint(object_from_world, up, up_object);
    T extent2(0.0);
    for (int k = 0; k < 3; ++k) extent2 += exp(T(2.0) * log_axes[k]) * up_object[k] * up_object[k];
    const T height = up[0] * center[0] + up[1] * center[1] + up[2] * center[2] + T(offset);
    residual[0] = T(scale) * (height - sqrt(extent2));
    return true;
  }
};

Ellipsoid FromShape(const Eigen::Vector3d& center, const Eigen::Matrix3d& shape, double min_axis,
                    double max_axis) {
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(0.5 * (shape + shape.transpose()));
  Eigen::Matrix3d axes;
  axes.col(0) = eig.eigenvectors().col(2);
  axes.col(1) = eig.eigenvectors().col(1);
  axes.col(2) = axes.col(0).cross(axes.col(1));
  Ellipsoid ellipsoid;
  ellipsoid.center = center;
  ellipsoid.rotation = Eigen::Quaterniond(axes).normalized();
  for (int k = 0; k < 3; ++k) {
    const double value = std::max(0.0, eig.eigenvalues()[2 - k]);
    ellipsoid.semi_axes[k] = std::clamp(std::sqrt(value), min_axis, max_axis);
  }
  return ellipsoid;
}

// Least-squares intersection of the centre rays; nullopt without parallax.
std::optional<Eigen::Vector3d> IntersectRays(
    const std::vector<const ObjectObservation*>& observations, double min_parallax_rad) {
  if (observations.size() < 2) return std::nullopt;
  Eigen::Matrix3d a = Eigen::Matrix3d::Zero();
  Eigen::Vector3d b = Eigen::Vector3d::Zero();
  double max_angle = 0.0;
  std::vector<Eigen::Vector3d> rays;
  for (const ObjectObservation* observation : observations) {
    const Eigen::Vector3d ray = CentreRay(*observation);
    for (const Eigen::Vector3d& other : rays) {
      max_angle = std::max(max_angle, std::acos(std::clamp(ray.dot(other), -1.0, 1.0)));
    }
    rays.push_back(ray);
    const Eigen::Matrix3d projector = Eigen::Matrix3d::Identity() - ray * ray.transpose();
    a += projector;
    b += projector * CameraCentre(observation->plane);
  }
  if (max_angle < min_parallax_rad) return std::nullopt;
  const Eigen::Vector3d point = a.ldlt().solve(b);
  if (!point.allFinite()) return std::nullopt;
  for (const ObjectObservation* observation : observations) {
    if ((observation->plane.plane_from_world * point).z() <= 0.0) return std::nullopt;
  }
  return point;
}

}  // namespace

void EllipsoidInitOptions::Check() const {
  if (!(min_parallax_deg >= 0.0 && min_parallax_deg < 90.0)) {
    ThrowInputError("init.min_parallax_deg", "must be in [0, 90)");
  }
  if (!(min_semi_axis_m > 0.0 && max_semi_axis_m > min_semi_axis_m)) {
    ThrowInputError("init.max_semi_axis_m", "must exceed min_semi_axis_m > 0");
  }
  if (min_points < 3) ThrowInputError("init.min_points", "must be at least 3");
}

void EllipsoidRefineOptions::Check() const {
  if (!std::isfinite(shape_prior_log_aspect)) {
    ThrowInputError("refine.shape_prior_log_aspect", "must be finite");
  }
  if (!(shape_prior_log_horizontal_aspect >= 0.0) ||
      !std::isfinite(shape_prior_log_horizontal_aspect)) {
    ThrowInputError("refine.shape_prior_log_horizontal_aspect", "must be finite and >= 0");
  }
  if (up && !IsUsableDirection(*up)) {
    ThrowInputError("refine.up", "must be a finite non-zero vector (length in [1e-100, 1e100])");
  }
  if (!(sigma > 0.0)) ThrowInputError("refine.sigma", "must be > 0");
  if (!(relative_sigma >= 0.0)) ThrowInputError("refine.relative_sigma", "must be >= 0");
  if (!(huber_scale > 0.0)) ThrowInputError("refine.huber_scale", "must be > 0");
  if (!(centre_weight_per_observation >= 0.0)) {
    ThrowInputError("refine.centre_weight_per_observation", "must be >= 0");
  }
  if (!(max_centre_weight >= 0.0)) ThrowInputError("refine.max_centre_weight", "must be >= 0");
  if (!(shape_prior_weight >= 0.0)) ThrowInputError("refine.shape_prior_weight", "must be >= 0");
  if (!(size_prior_m >= 0.0) || !std::isfinite(size_prior_m)) {
    ThrowInputError("refine.size_prior_m", "must be finite and >= 0 (0: no prior)");
  }
  if (!(size_prior_log_sigma > 0.0) || !std::isfinite(size_prior_log_sigma)) {
    ThrowInputError("refine.size_prior_log_sigma", "must be finite and > 0");
  }
  if (!(size_prior_weight_per_observation >= 0.0) ||
      !std::isfinite(size_prior_weight_per_observation)) {
    ThrowInputError("refine.size_prior_weight_per_observation", "must be finite and >= 0");
  }
  if (!(ground_sigma_m > 0.0) || !std::isfinite(ground_sigma_m)) {
    ThrowInputError("refine.ground_sigma_m", "must be finite and > 0");
  }
  if (!(ground_weight_per_observation >= 0.0) || !std::isfinite(ground_weight_per_observation)) {
    ThrowInputError("refine.ground_weight_per_observation", "must be finite and >= 0");
  }
  if (ground && (!ground->normal.allFinite() || std::abs(ground->normal.norm() - 1.0) > 1e-6 ||
                 !std::isfinite(ground->offset))) {
    ThrowInputError("refine.ground", "must have a finite unit normal and a finite offset");
  }
  if (max_iterations < 0) ThrowInputError("refine.max_iterations", "must be >= 0");
  if (!(min_semi_axis_m > 0.0 && max_semi_axis_m > min_semi_axis_m)) {
    ThrowInputError("refine.max_semi_axis_m", "must exceed min_semi_axis_m > 0");
  }
}

std::optional<Ellipsoid> InitializeEllipsoidFromConics(
    const std::vector<const ObjectObservation*>& observations,
    const EllipsoidInitOptions& options) {
  const int n = static_cast<int>(observations.size());
  if (n < 3) return std::nullopt;
  // Normalize the world: origin near the object, unit distance to the cameras.
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  if (const std::optional<Eigen::Vector3d> point =
          IntersectRays(observations, options.min_parallax_deg * kPi / 180.0)) {
    origin = *point;
  } else {
    for (const ObjectObservation* o : observations) origin += CameraCentre(o->plane);
    origin /= n;
  }
  double scale = 0.0;
  for (const ObjectObservation* o : observations) {
    scale += (CameraCentre(o->plane) - origin).norm();
  }
  scale /= n;
  if (!(scale > 1e-9)) return std::nullopt;

  // Unknowns: the 10 entries of symmetric Q* (upper triangle), then one scale per view.
  constexpr int kIndex[4][4] = {{0, 1, 2, 3}, {1, 4, 5, 6}, {2, 5, 7, 8}, {3, 6, 8, 9}};
  constexpr int kPairs[6][2] = {{0, 0}, {0, 1}, {0, 2}, {1, 1}, {1, 2}, {2, 2}};
  Eigen::MatrixXd system = Eigen::MatrixXd::Zero(6 * n, 10 + n);
  for (int v = 0; v < n; ++v) {
    const ObjectObservation& o = *observations[v];
    const Eigen::Matrix3d r = o.plane.plane_from_world.rotation.toRotationMatrix();
    Eigen::Matrix<double, 3, 4> p;
    p.leftCols<3>() = r;
    p.col(3) = (r * origin + o.plane.plane_from_world.translation) / scale;
    Eigen::Matrix3d conic = EllipseToDualConic(o.ellipse);
    conic /= conic.norm();
    for (int e = 0; e < 6; ++e) {
      const int i = kPairs[e][0];
      const int j = kPairs[e][1];
      for (int k = 0; k < 4; ++k) {
        for (int l = 0; l < 4; ++l) {
          system(6 * v + e, kIndex[k][l]) += p(i, k) * p(j, l);
        }
      }
      system(6 * v + e, 10 + v) = -conic(i, j);
    }
  }
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(system, Eigen::ComputeFullV);
  const Eigen::VectorXd solution = svd.matrixV().col(10 + n - 1);
  Eigen::Matrix4d dual;
  for (int k = 0; k < 4; ++k) {
    for (int l = 0; l < 4; ++l) dual(k, l) = solution[kIndex[k][l]];
  }
  std::optional<Ellipsoid> normalized = DualQuadricToEllipsoid(dual);
  if (!normalized) return std::nullopt;
  Ellipsoid ellipsoid = *normalized;
  ellipsoid.center = scale * normalized->center + origin;
  ellipsoid.semi_axes = scale * normalized->semi_axes;
  if (!(ellipsoid.semi_axes.maxCoeff() <= options.max_semi_axis_m) ||
      !(ellipsoid.semi_axes.minCoeff() >= 0.2 * options.min_semi_axis_m)) {
    return std::nullopt;
  }
  ellipsoid.semi_axes = ellipsoid.semi_axes.cwiseMax(options.min_semi_axis_m);
  for (const ObjectObservation* o : observations) {
    if (!ProjectEllipsoidDualConic(ellipsoid, o->plane)) return std::nullopt;
  }
  return ellipsoid;
}

namespace {

// The 3x3 covariance S whose projections B_i^T S B_i (B_i: the plane's x, y
// axes in the world) best match every ellipse scaled by its depth squared,
// with a weak pull to a sphere of the mean size for unobserved directions.
std::optional<Ellipsoid> ShapeAboutCentre(const std::vector<const ObjectObservation*>& observations,
                                          const Eigen::Vector3d& center,
                                          const EllipsoidInitOptions& options) {
  // Unknowns: S00 S01 S02 S11 S12 S22; per view B^T S B = depth^2 M.
  constexpr int kIndex[3][3] = {{0, 1, 2}, {1, 3, 4}, {2, 4, 5}};
  Eigen::Matrix<double, 6, 6> normal = Eigen::Matrix<double, 6, 6>::Zero();
  Eigen::Matrix<double, 6, 1> rhs = Eigen::Matrix<double, 6, 1>::Zero();
  double mean_variance = 0.0;
  for (const ObjectObservation* o : observations) {
    const double depth = (o->plane.plane_from_world * center).z();
    if (!(depth > 0.0)) return std::nullopt;
    const Eigen::Matrix<double, 3, 2> basis =
        o->plane.plane_from_world.rotation.conjugate().toRotationMatrix().leftCols<2>();
    const Eigen::Matrix2d target = depth * depth * o->ellipse.ShapeMatrix();
    mean_variance += 0.5 * target.trace();
    constexpr int kPairs[3][2] = {{0, 0}, {0, 1}, {1, 1}};
    for (const auto& pair : kPairs) {
      Eigen::Matrix<double, 6, 1> row = Eigen::Matrix<double, 6, 1>::Zero();
      for (int k = 0; k < 3; ++k) {
        for (int l = 0; l < 3; ++l) row[kIndex[k][l]] += basis(k, pair[0]) * basis(l, pair[1]);
      }
      normal += row * row.transpose();
      rhs += row * target(pair[0], pair[1]);
    }
  }
  mean_variance /= static_cast<double>(observations.size());
  // A weak pull towards a sphere of the mean size fills unobserved directions.
  const double lambda = 0.05;
  const Eigen::Matrix<double, 6, 1> sphere =
      (Eigen::Matrix<double, 6, 1>() << mean_variance, 0, 0, mean_variance, 0, mean_variance)
          .finished();
  normal += lambda * Eigen::Matrix<double, 6, 6>::Identity();
  rhs += lambda * sphere;
  const Eigen::Matrix<double, 6, 1> s = normal.ldlt().solve(rhs);
  Eigen::Matrix3d shape;
  for (int k = 0; k < 3; ++k) {
    for (int l = 0; l < 3; ++l) shape(k, l) = s[kIndex[k][l]];
  }
  if (!shape.allFinite()) return std::nullopt;
  return FromShape(center, shape, options.min_semi_axis_m, options.max_semi_axis_m);
}

}  // namespace

std::optional<Ellipsoid> InitializeEllipsoidFromRays(
    const std::vector<const ObjectObservation*>& observations,
    const EllipsoidInitOptions& options) {
  const std::optional<Eigen::Vector3d> center =
      IntersectRays(observations, options.min_parallax_deg * kPi / 180.0);
  if (!center) return std::nullopt;
  return ShapeAboutCentre(observations, *center, options);
}

GroundPlane GroundPlane::Through(const Eigen::Vector3d& point, const Eigen::Vector3d& up) {
  GroundPlane plane;
  plane.normal = up.normalized();
  plane.offset = -plane.normal.dot(point);
  return plane;
}

double LowestPointHeight(const Ellipsoid& ellipsoid, const GroundPlane& ground) {
  const Eigen::Vector3d up_object = ellipsoid.rotation.conjugate() * ground.normal;
  const double extent = std::sqrt(up_object.cwiseAbs2().dot(ellipsoid.semi_axes.cwiseAbs2()));
  return ground.Height(ellipsoid.center) - extent;
}

std::optional<Ellipsoid> InitializeEllipsoidOnGround(
    const std::vector<const ObjectObservation*>& observations, const GroundPlane& ground,
    const EllipsoidInitOptions& options) {
  constexpr int kSamples = 64;
  std::vector<Eigen::Vector3d> centres;
  for (const ObjectObservation* o : observations) {
    const Eigen::Vector3d camera = CameraCentre(o->plane);
    const double camera_height = ground.Height(camera);
    if (!(camera_height > 0.0)) return std::nullopt;
    const Eigen::Matrix3d world_from_plane =
        o->plane.plane_from_world.rotation.conjugate().toRotationMatrix();
    // The lowest ray through the ellipse.
    Eigen::Vector3d lowest = Eigen::Vector3d::Zero();
    double lowest_dot = 0.0;
    const Eigen::Matrix2d axes =
        Eigen::Rotation2Dd(o->ellipse.angle).toRotationMatrix() * o->ellipse.semi_axes.asDiagonal();
    for (int s = 0; s < kSamples; ++s) {
      const double t = 2.0 * kPi * s / kSamples;
      const Eigen::Vector2d p =
          o->ellipse.center + axes * Eigen::Vector2d(std::cos(t), std::sin(t));
      const Eigen::Vector3d ray =
          (world_from_plane * Eigen::Vector3d(p.x(), p.y(), 1.0)).normalized();
      const double down = ray.dot(ground.normal);
      if (down < lowest_dot) {
        lowest_dot = down;
        lowest = ray;
      }
    }
    if (!(lowest_dot < -1e-4)) continue;  // nothing of it below the horizon
    const Eigen::Vector3d contact = camera + lowest * (camera_height / -lowest_dot);
    const Eigen::Vector3d to_contact = contact - camera;
    const double distance = (to_contact - to_contact.dot(ground.normal) * ground.normal).norm();
    const Eigen::Vector3d ray = CentreRay(*o);
    const double horizontal = (ray - ray.dot(ground.normal) * ground.normal).norm();
    if (!(horizontal > 1e-3)) continue;
    const Eigen::Vector3d centre = camera + ray * (distance / horizontal);
    if (!((o->plane.plane_from_world * centre).z() > 0.0)) continue;
    centres.push_back(centre);
  }
  if (centres.empty()) return std::nullopt;
  Eigen::Vector3d centre;
  for (int k = 0; k < 3; ++k) {
    std::vector<double> values;
    for (const Eigen::Vector3d& c : centres) values.push_back(c[k]);
    std::nth_element(values.begin(), values.begin() + values.size() / 2, values.end());
    centre[k] = values[values.size() / 2];
  }
  std::optional<Ellipsoid> ellipsoid = ShapeAboutCentre(observations, centre, options);
  if (!ellipsoid) return std::nullopt;
  // Rest it on the ground: lift or lower the centre by its lowest point's height.
  ellipsoid->center -= LowestPointHeight(*ellipsoid, ground) * ground.normal;
  for (const ObjectObservation* o : observations) {
    if (!((o->plane.plane_from_world * ellipsoid->center).z() > 0.0)) return std::nullopt;
  }
  return ellipsoid;
}

std::optional<Ellipsoid> InitializeEllipsoidFromPoints(const std::vector<Eigen::Vector3d>& points,
                                                       const EllipsoidInitOptions& options) {
  if (static_cast<int>(points.size()) < options.min_points) return std::nullopt;
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  for (const Eigen::Vector3d& p : points) centroid += p;
  centroid /= static_cast<double>(points.size());
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();
  for (const Eigen::Vector3d& p : points) {
    covariance += (p - centroid) * (p - centroid).transpose();
  }
  covariance /= static_cast<double>(points.size());
  // Semi-axes of two standard deviations.
  return FromShape(centroid, 4.0 * covariance, options.min_semi_axis_m, options.max_semi_axis_m);
}

bool EvaluateWassersteinResidual(const ObjectObservation& observation, double sigma,
                                 const double* center, const double* angle_axis,
                                 const double* log_axes, double* residual, double* jacobian) {
  const WassersteinCostFunction cost(observation, sigma);
  const double* parameters[3] = {center, angle_axis, log_axes};
  double blocks[3][15];
  double* jacobians[3] = {blocks[0], blocks[1], blocks[2]};
  if (!cost.Evaluate(parameters, residual, jacobian != nullptr ? jacobians : nullptr)) {
    return false;
  }
  if (jacobian != nullptr) {
    for (int r = 0; r < 5; ++r) {
      for (int b = 0; b < 3; ++b) {
        for (int c = 0; c < 3; ++c) jacobian[r * 9 + 3 * b + c] = blocks[b][r * 3 + c];
      }
    }
  }
  return true;
}

void EvaluateGroundResidual(const GroundPlane& ground, double scale, const double* center,
                            const double* angle_axis, const double* log_axes, double* residual,
                            double* jacobian) {
  ceres::AutoDiffCostFunction<GroundCost, 1, 3, 3, 3> cost(
      new GroundCost{ground.normal, ground.offset, scale});
  const double* parameters[3] = {center, angle_axis, log_axes};
  if (jacobian == nullptr) {
    cost.Evaluate(parameters, residual, nullptr);
    return;
  }
  double* jacobians[3] = {jacobian, jacobian + 3, jacobian + 6};
  cost.Evaluate(parameters, residual, jacobians);
}

void EvaluateAspectPriorResidual(const Eigen::Vector3d& up, double log_aspect,
                                 double log_horizontal_aspect, double sqrt_weight,
                                 const double* angle_axis, const double* log_axes, double* residual,
                                 double* jacobian) {
  ceres::AutoDiffCostFunction<AspectPriorCost, 3, 3, 3> cost(
      new AspectPriorCost{up.normalized(), log_aspect, log_horizontal_aspect, sqrt_weight});
  const double* parameters[2] = {angle_axis, log_axes};
  if (jacobian == nullptr) {
    cost.Evaluate(parameters, residual, nullptr);
    return;
  }
  double blocks[2][9] = {};  // (filled by Evaluate; zeroed for the compiler)
  double* jacobians[2] = {blocks[0], blocks[1]};
  cost.Evaluate(parameters, residual, jacobians);
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) {
      jacobian[6 * r + c] = blocks[0][3 * r + c];
      jacobian[6 * r + 3 + c] = blocks[1][3 * r + c];
    }
  }
}

double ObservationSigma(const ObjectObservation& observation,
                        const EllipsoidRefineOptions& options) {
  const double size = std::sqrt(observation.ellipse.semi_axes.prod());
  return std::sqrt(options.sigma * options.sigma + std::pow(options.relative_sigma * size, 2));
}

double RelativeWasserstein2(const ObjectObservation& observation, const Ellipsoid& ellipsoid,
                            double failure_cost) {
  const std::optional<Eigen::Matrix3d> dual =
      ProjectEllipsoidDualConic(ellipsoid, observation.plane);
  const std::optional<Gaussian2d> predicted =
      dual ? DualConicToGaussian(*dual) : std::optional<Gaussian2d>();
  return predicted ? Wasserstein2SquaredFrobenius(*predicted, observation.gaussian) /
                         observation.ellipse.semi_axes.prod()
                   : failure_cost;
}

RelativeWassersteinFit RelativeWassersteinErrors(
    const std::vector<const ObjectObservation*>& observations, const Ellipsoid& ellipsoid,
    double failure_cost) {
  RelativeWassersteinFit fit;
  if (observations.empty()) return fit;
  std::vector<double> relative;  // W2 / size^2 per observation
  relative.reserve(observations.size());
  for (const ObjectObservation* o : observations) {
    relative.push_back(RelativeWasserstein2(*o, ellipsoid, failure_cost));
  }
  double total = 0.0;
  for (const double r : relative) total += r;
  fit.rms = std::sqrt(total / static_cast<double>(relative.size()));
  // The upper median (of an even count, the larger middle value); an error
  // that is not a number counts as the worst (and keeps the ordering strict).
  for (double& r : relative) {
    if (std::isnan(r)) r = std::numeric_limits<double>::infinity();
  }
  const auto middle = relative.begin() + static_cast<std::ptrdiff_t>(relative.size() / 2);
  std::nth_element(relative.begin(), middle, relative.end());
  fit.median = std::sqrt(*middle);
  return fit;
}

double TotalWasserstein(const std::vector<const ObjectObservation*>& observations,
                        const Ellipsoid& ellipsoid, double failure_cost) {
  double total = 0.0;
  for (const ObjectObservation* o : observations) {
    const std::optional<Eigen::Matrix3d> dual = ProjectEllipsoidDualConic(ellipsoid, o->plane);
    const std::optional<Gaussian2d> predicted =
        dual ? DualConicToGaussian(*dual) : std::optional<Gaussian2d>();
    total += predicted ? Wasserstein2SquaredFrobenius(*predicted, o->gaussian) : failure_cost;
  }
  return total;
}

Ellipsoid MakeUpright(const Ellipsoid& ellipsoid) {
  const Eigen::Matrix3d r = ellipsoid.rotation.toRotationMatrix();
  int vertical = 0;
  for (int k = 1; k < 3; ++k) {
    if (std::abs(r(2, k)) > std::abs(r(2, vertical))) vertical = k;
  }
  const int first = vertical == 0 ? 1 : 0;
  const int second = vertical == 2 ? 1 : 2;
  const Eigen::Vector3d x = r.col(first);
  const double yaw = std::atan2(x.y(), x.x());
  Ellipsoid upright = ellipsoid;
  upright.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()));
  upright.semi_axes = Eigen::Vector3d(ellipsoid.semi_axes[first], ellipsoid.semi_axes[second],
                                      ellipsoid.semi_axes[vertical]);
  return upright;
}

namespace {

// The refinement's parameters at an ellipsoid: centre, angle-axis
// world_from_object (yaw only when gravity-aligned) and log semi-axes
// (inside the bounds).
struct RefineParameters {
  double center[3];
  double angle_axis[3];
  double log_axes[3];

  RefineParameters(const Ellipsoid& ellipsoid, const EllipsoidRefineOptions& options) {
    const Ellipsoid start = options.gravity_aligned ? MakeUpright(ellipsoid) : ellipsoid;
    const Eigen::AngleAxisd aa(start.rotation.normalized());
    const Eigen::Vector3d v = aa.angle() * aa.axis();
    for (int k = 0; k < 3; ++k) {
      center[k] = start.center[k];
      angle_axis[k] = v[k];
      log_axes[k] = std::log(std::clamp(start.semi_axes[k], options.min_semi_axis_m * 1.001,
                                        options.max_semi_axis_m * 0.999));
    }
    if (options.gravity_aligned) angle_axis[0] = angle_axis[1] = 0.0;
  }
};

// The refinement's problem at the parameters: one Wasserstein residual per
// usable observation (those whose prediction fails at the start are left
// out) and the priors. Returns the observations used.
std::vector<const ObjectObservation*> BuildRefineProblem(
    const std::vector<const ObjectObservation*>& observations,
    const std::optional<Eigen::Vector3d>& point_centroid, const EllipsoidRefineOptions& options,
    double* center, double* angle_axis, double* log_axes, ceres::Problem* problem) {
  std::vector<const ObjectObservation*> used;
  for (const ObjectObservation* o : observations) {
    if (o->truncated) continue;
    auto* cost = new WassersteinCostFunction(*o, ObservationSigma(*o, options));
    double residual[5];
    const double* parameters[3] = {center, angle_axis, log_axes};
    // Residuals that fail at the start (ellipsoid behind the plane) would
    // make the problem infeasible; leave them out.
    if (!cost->Evaluate(parameters, residual, nullptr)) {
      delete cost;
      continue;
    }
    problem->AddResidualBlock(cost, new ceres::HuberLoss(options.huber_scale), center, angle_axis,
                              log_axes);
    used.push_back(o);
  }
  if (used.empty()) return used;
  if (point_centroid) {
    const double weight =
        std::min(options.centre_weight_per_observation * static_cast<double>(used.size()),
                 options.max_centre_weight);
    if (weight > 0.0) {
      auto* cost = new ceres::AutoDiffCostFunction<CentreCost, 3, 3>(
          new CentreCost{*point_centroid, std::sqrt(weight)});
      problem->AddResidualBlock(cost, nullptr, center);
    }
  }
  if (options.shape_prior_weight > 0.0) {
    const double sqrt_weight =
        std::sqrt(options.shape_prior_weight * static_cast<double>(used.size()));
    if (options.up && (options.shape_prior_log_aspect != 0.0 ||
                       options.shape_prior_log_horizontal_aspect != 0.0)) {
      auto* cost = new ceres::AutoDiffCostFunction<AspectPriorCost, 3, 3, 3>(
          new AspectPriorCost{options.up->normalized(), options.shape_prior_log_aspect,
                              options.shape_prior_log_horizontal_aspect, sqrt_weight});
      problem->AddResidualBlock(cost, nullptr, angle_axis, log_axes);
    } else {
      auto* cost =
          new ceres::AutoDiffCostFunction<ShapePriorCost, 3, 3>(new ShapePriorCost{sqrt_weight});
      problem->AddResidualBlock(cost, nullptr, log_axes);
    }
  }
  if (options.size_prior_m > 0.0) {
    const double weight =
        std::max(1.0, options.size_prior_weight_per_observation * static_cast<double>(used.size()));
    auto* cost = new ceres::AutoDiffCostFunction<SizePriorCost, 1, 3>(new SizePriorCost{
        std::log(options.size_prior_m), std::sqrt(weight) / options.size_prior_log_sigma});
    problem->AddResidualBlock(cost, nullptr, log_axes);
  }
  if (options.ground && options.ground_weight_per_observation > 0.0) {
    const double weight =
        std::max(1.0, options.ground_weight_per_observation * static_cast<double>(used.size()));
    auto* cost = new ceres::AutoDiffCostFunction<GroundCost, 1, 3, 3, 3>(
        new GroundCost{options.ground->normal, options.ground->offset,
                       std::sqrt(weight) / options.ground_sigma_m});
    problem->AddResidualBlock(cost, nullptr, center, angle_axis, log_axes);
  }
  if (options.gravity_aligned) {
    problem->SetManifold(angle_axis, new ceres::SubsetManifold(3, {0, 1}));
  }
  for (int k = 0; k < 3; ++k) {
    problem->SetParameterLowerBound(log_axes, k, std::log(options.min_semi_axis_m));
    problem->SetParameterUpperBound(log_axes, k, std::log(options.max_semi_axis_m));
  }
  return used;
}

// The parameters at an ellipsoid and the refinement's problem on them.
struct RefineProblem {
  RefineParameters parameters;
  ceres::Problem problem;
  std::vector<const ObjectObservation*> used;

  RefineProblem(const std::vector<const ObjectObservation*>& observations,
                const std::optional<Eigen::Vector3d>& point_centroid,
                const EllipsoidRefineOptions& options, const Ellipsoid& ellipsoid)
      : parameters(ellipsoid, options), problem(OwningProblemOptions()) {
    used = BuildRefineProblem(observations, point_centroid, options, parameters.center,
                              parameters.angle_axis, parameters.log_axes, &problem);
  }

  static ceres::Problem::Options OwningProblemOptions() {
    ceres::Problem::Options options;
    options.manifold_ownership = ceres::TAKE_OWNERSHIP;
    return options;
  }
};

}  // namespace

EllipsoidRefineSummary RefineEllipsoid(const std::vector<const ObjectObservation*>& observations,
                                       const std::optional<Eigen::Vector3d>& point_centroid,
                                       const EllipsoidRefineOptions& options,
                                       Ellipsoid* ellipsoid) {
  EllipsoidRefineSummary summary;
  RefineProblem refine(observations, point_centroid, options, *ellipsoid);
  double* center = refine.parameters.center;
  double* angle_axis = refine.parameters.angle_axis;
  double* log_axes = refine.parameters.log_axes;
  ceres::Problem& problem = refine.problem;
  const std::vector<const ObjectObservation*>& used = refine.used;
  summary.residuals = static_cast<int>(used.size());
  if (used.empty()) return summary;
  ceres::Solver::Options solver_options;
  solver_options.linear_solver_type = ceres::DENSE_QR;
  solver_options.max_num_iterations = options.max_iterations;
  solver_options.num_threads = 1;
  solver_options.logging_type = ceres::SILENT;
  solver_options.minimizer_progress_to_stdout = false;
  ceres::Solver::Summary solver_summary;
  ceres::Solve(solver_options, &problem, &solver_summary);
  summary.initial_cost = solver_summary.initial_cost;
  summary.final_cost = solver_summary.final_cost;
  summary.iterations = static_cast<int>(solver_summary.iterations.size());
  summary.converged = solver_summary.termination_type == ceres::CONVERGENCE;
  if (options.size_prior_m > 0.0) {
    // Seen with little parallax, scaling the ellipsoid about the cameras
    // barely changes its outlines: the optimizer crawls along that valley
    // and stops long before the prior's size. Step along it directly (about
    // the mean camera centre, to the prior's size and half-way in log
    // scale) and keep a step that lowers the total cost; then polish.
    Eigen::Vector3d eye = Eigen::Vector3d::Zero();
    for (const ObjectObservation* o : used) eye += CameraCentre(o->plane);
    eye /= static_cast<double>(used.size());
    const double log_size = (log_axes[0] + log_axes[1] + log_axes[2]) / 3.0;
    const double full_step = std::log(options.size_prior_m) - log_size;
    const Eigen::Vector3d c0(center[0], center[1], center[2]);
    const double a0[3] = {log_axes[0], log_axes[1], log_axes[2]};
    // Moves the parameters `step` (log scale) along the valley from the solve's end.
    const auto place = [&](double step) {
      const Eigen::Vector3d c = eye + std::exp(step) * (c0 - eye);
      for (int k = 0; k < 3; ++k) {
        center[k] = c[k];
        log_axes[k] = std::clamp(a0[k] + step, std::log(options.min_semi_axis_m),
                                 std::log(options.max_semi_axis_m));
      }
    };
    double best_cost = solver_summary.final_cost;
    double best_step = 0.0;
    for (const double step : {full_step, 0.5 * full_step}) {
      if (std::abs(step) < 1e-3) continue;
      place(step);
      double cost = 0.0;
      if (problem.Evaluate(ceres::Problem::EvaluateOptions(), &cost, nullptr, nullptr, nullptr) &&
          std::isfinite(cost) && cost < best_cost) {
        best_cost = cost;
        best_step = step;
      }
    }
    place(best_step);
    if (best_step != 0.0) {
      ceres::Solver::Summary polish;
      ceres::Solve(solver_options, &problem, &polish);
      summary.final_cost = polish.final_cost;
      summary.iterations += static_cast<int>(polish.iterations.size());
    }
  }

  Ellipsoid refined;
  refined.center = Eigen::Vector3d(center[0], center[1], center[2]);
  const Eigen::Vector3d v(angle_axis[0], angle_axis[1], angle_axis[2]);
  const double angle = v.norm();
  refined.rotation = angle > 0.0 ? Eigen::Quaterniond(Eigen::AngleAxisd(angle, v / angle))
                                 : Eigen::Quaterniond::Identity();
  for (int k = 0; k < 3; ++k) refined.semi_axes[k] = std::exp(log_axes[k]);
  if (refined.center.allFinite() && refined.semi_axes.allFinite()) *ellipsoid = refined;
  summary.rms_wasserstein =
      std::sqrt(TotalWasserstein(used, *ellipsoid) / static_cast<double>(used.size()));
  const RelativeWassersteinFit fit = RelativeWassersteinErrors(used, *ellipsoid);
  summary.relative_rms = fit.rms;
  summary.relative_median = fit.median;
  return summary;
}

std::optional<Eigen::Matrix3d> CentreCovariance(
    const std::vector<const ObjectObservation*>& observations,
    const std::optional<Eigen::Vector3d>& point_centroid, const EllipsoidRefineOptions& options,
    const Ellipsoid& ellipsoid) {
  RefineProblem refine(observations, point_centroid, options, ellipsoid);
  if (refine.used.empty()) return std::nullopt;
  ceres::Problem& problem = refine.problem;
  ceres::Problem::EvaluateOptions evaluate;
  evaluate.parameter_blocks = {refine.parameters.center, refine.parameters.angle_axis,
                               refine.parameters.log_axes};
  ceres::CRSMatrix crs;
  if (!problem.Evaluate(evaluate, nullptr, nullptr, nullptr, &crs)) return std::nullopt;
  Eigen::MatrixXd jacobian = Eigen::MatrixXd::Zero(crs.num_rows, crs.num_cols);
  for (int r = 0; r < crs.num_rows; ++r) {
    for (int i = crs.rows[r]; i < crs.rows[r + 1]; ++i) jacobian(r, crs.cols[i]) = crs.values[i];
  }
  if (!jacobian.allFinite() || crs.num_cols < 3) return std::nullopt;
  // The centre's marginal: the inverse of the Schur complement of the
  // information over the other parameters (pseudo-inverted: directions no
  // residual constrains carry no information about the centre).
  const Eigen::MatrixXd information = jacobian.transpose() * jacobian;
  const int others = crs.num_cols - 3;
  Eigen::Matrix3d reduced = information.topLeftCorner<3, 3>();
  if (others > 0) {
    const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eigen(
        information.bottomRightCorner(others, others));
    const Eigen::VectorXd values = eigen.eigenvalues();
    const double floor = 1e-12 * std::max(1.0, values.cwiseAbs().maxCoeff());
    Eigen::VectorXd inverse(others);
    for (int k = 0; k < others; ++k) inverse[k] = values[k] > floor ? 1.0 / values[k] : 0.0;
    const Eigen::MatrixXd pseudo =
        eigen.eigenvectors() * inverse.asDiagonal() * eigen.eigenvectors().transpose();
    const Eigen::MatrixXd cross = information.topRightCorner(3, others);
    reduced -= cross * pseudo * cross.transpose();
  }
  reduced = 0.5 * (reduced + reduced.transpose());
  // Information in some direction below 1e-12 of the best-fixed one's is
  // round-off: that direction is unconstrained.
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> centre(reduced);
  if (centre.info() != Eigen::Success ||
      !(centre.eigenvalues().minCoeff() > 1e-12 * centre.eigenvalues().maxCoeff())) {
    return std::nullopt;
  }
  Eigen::Matrix3d covariance = centre.eigenvectors() *
                               centre.eigenvalues().cwiseInverse().asDiagonal() *
                               centre.eigenvectors().transpose();
  covariance = 0.5 * (covariance + covariance.transpose());
  if (!covariance.allFinite()) return std::nullopt;
  return covariance;
}

double LargestSigma(const Eigen::Matrix3d& covariance) {
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eigen(covariance, Eigen::EigenvaluesOnly);
  return std::sqrt(std::max(0.0, eigen.eigenvalues().maxCoeff()));
}

}  // namespace mcoo::objects
