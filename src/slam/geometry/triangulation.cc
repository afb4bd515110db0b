#include "slam/geometry/triangulation.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

#include "graph/util/error.h"
#include "slam/geometry/bearing_residual.h"

namespace mcoo {

namespace {

// A ray in the world frame, with what the Gauss-Newton step needs.
struct WorldRay {
  Eigen::Vector3d centre;
  Eigen::Vector3d direction;  // unit
  Eigen::Matrix3d cam_from_world_rotation;
  Eigen::Matrix<double, 2, 3> tangent_basis_t;
};

std::vector<WorldRay> ToWorldRays(const std::vector<BearingRay>& rays) {
  std::vector<WorldRay> world_rays;
  world_rays.reserve(rays.size());
  for (const BearingRay& ray : rays) {
    const Rigid3d world_from_cam = ray.world_from_body * ray.body_from_cam;
    WorldRay world_ray;
    world_ray.centre = world_from_cam.translation;
    world_ray.cam_from_world_rotation = world_from_cam.rotation.toRotationMatrix().transpose();
    world_ray.direction = (world_from_cam.rotation * ray.bearing_in_cam).normalized();
    world_ray.tangent_basis_t = TangentBasis(ray.bearing_in_cam).transpose();
    world_rays.push_back(world_ray);
  }
  return world_rays;
}

std::optional<Eigen::Vector3d> Midpoint(const std::vector<WorldRay>& rays) {
  if (rays.size() < 2) return std::nullopt;
  Eigen::Matrix3d normal = Eigen::Matrix3d::Zero();
  Eigen::Vector3d rhs = Eigen::Vector3d::Zero();
  for (const WorldRay& ray : rays) {
    const Eigen::Matrix3d projector =
        Eigen::Matrix3d::Identity() - ray.direction * ray.direction.transpose();
    normal += projector;
    rhs += projector * ray.centre;
  }
  // Parallel rays leave the system singular along their common direction.
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eigen(normal);
  const Eigen::Vector3d values = eigen.eigenvalues();
  if (!(values(0) > 1e-12 * std::max(1.0, values(2)))) return std::nullopt;
  const Eigen::Vector3d point = eigen.eigenvectors() * (values.cwiseInverse().asDiagonal() *
                                                        (eigen.eigenvectors().transpose() * rhs));
  if (!point.allFinite()) return std::nullopt;
  return point;
}

double SquaredError(const std::vector<WorldRay>& rays, const Eigen::Vector3d& point) {
  double cost = 0.0;
  for (const WorldRay& ray : rays) {
    const Eigen::Vector3d in_cam = ray.cam_from_world_rotation * (point - ray.centre);
    cost += (ray.tangent_basis_t * in_cam.normalized()).squaredNorm();
  }
  return cost;
}

// Gauss-Newton on the tangent-plane residuals; keeps only improving steps.
Eigen::Vector3d Refine(const std::vector<WorldRay>& rays, const Eigen::Vector3d& initial,
                       int max_iterations) {
  Eigen::Vector3d point = initial;
  double cost = SquaredError(rays, point);
  for (int iteration = 0; iteration < max_iterations; ++iteration) {
    Eigen::Matrix3d hessian = Eigen::Matrix3d::Zero();
    Eigen::Vector3d gradient = Eigen::Vector3d::Zero();
    for (const WorldRay& ray : rays) {
      const Eigen::Vector3d in_cam = ray.cam_from_world_rotation * (point - ray.centre);
      const double depth = in_cam.norm();
      if (!(depth > 1e-12)) return point;
      const Eigen::Vector3d unit = in_cam / depth;
      const Eigen::Vector2d residual = ray.tangent_basis_t * unit;
      const Eigen::Matrix<double, 2, 3> jacobian =
          ray.tangent_basis_t * ((Eigen::Matrix3d::Identity() - unit * unit.transpose()) / depth) *
          ray.cam_from_world_rotation;
      hessian += jacobian.transpose() * jacobian;
      gradient += jacobian.transpose() * residual;
    }
    const Eigen::LDLT<Eigen::Matrix3d> ldlt(hessian);
    if (ldlt.info() != Eigen::Success) break;
    const Eigen::Vector3d step = -ldlt.solve(gradient);
    if (!step.allFinite()) break;
    const Eigen::Vector3d candidate = point + step;
    const double candidate_cost = SquaredError(rays, candidate);
    if (!(candidate_cost < cost)) break;
    point = candidate;
    cost = candidate_cost;
    if (step.norm() < 1e-12 * (1.0 + point.norm())) break;
  }
  return point;
}

double MaxPairwiseAngleDeg(const std::vector<Eigen::Vector3d>& directions) {
  double largest = 0.0;
  for (size_t i = 0; i < directions.size(); ++i) {
    for (size_t j = i + 1; j < directions.size(); ++j) {
      largest = std::max(largest, AngleDeg(directions[i], directions[j]));
    }
  }
  return largest;
}

}  // namespace

void TriangulationOptions::Check() const {
  if (!(min_parallax_deg >= 0.0 && min_parallax_deg < 90.0)) {
    ThrowInputError("min_parallax_deg", "must be in [0, 90)");
  }
  if (!(max_error_deg > 0.0 && max_error_deg <= 90.0)) {
    ThrowInputError("max_error_deg", "must be in (0, 90]");
  }
  if (max_iterations < 0 || max_iterations > 1000) {
    ThrowInputError("max_iterations", "must be in [0, 1000]");
  }
}

std::string_view TriangulationFailureName(TriangulationFailure failure) {
  switch (failure) {
    case TriangulationFailure::kNone:
      return "none";
    case TriangulationFailure::kTooFewRays:
      return "too few rays";
    case TriangulationFailure::kLowParallax:
      return "low parallax";
    case TriangulationFailure::kDegenerate:
      return "degenerate";
    case TriangulationFailure::kBehindCamera:
      return "behind camera";
    case TriangulationFailure::kLargeError:
      return "large error";
  }
  return "none";
}

std::optional<Eigen::Vector3d> TriangulateMidpoint(const std::vector<BearingRay>& rays) {
  return Midpoint(ToWorldRays(rays));
}

std::optional<TriangulatedPoint> TriangulateBearings(const TriangulationOptions& options,
                                                     const std::vector<BearingRay>& rays,
                                                     TriangulationFailure* failure) {
  options.Check();
  auto fail = [failure](TriangulationFailure reason) -> std::optional<TriangulatedPoint> {
    if (failure != nullptr) *failure = reason;
    return std::nullopt;
  };
  if (failure != nullptr) *failure = TriangulationFailure::kNone;
  if (rays.size() < 2) return fail(TriangulationFailure::kTooFewRays);

  const std::vector<WorldRay> world_rays = ToWorldRays(rays);
  std::vector<Eigen::Vector3d> directions;
  for (const WorldRay& ray : world_rays) directions.push_back(ray.direction);
  // Checked on the observed directions first: they are what makes the
  // linear system well conditioned.
  if (MaxPairwiseAngleDeg(directions) < options.min_parallax_deg) {
    return fail(TriangulationFailure::kLowParallax);
  }
  const std::optional<Eigen::Vector3d> midpoint = Midpoint(world_rays);
  if (!midpoint) return fail(TriangulationFailure::kDegenerate);
  // A midpoint behind a ray would send the refinement towards the antipode.
  for (const WorldRay& ray : world_rays) {
    if (!(ray.direction.dot(*midpoint - ray.centre) > 0.0)) {
      return fail(TriangulationFailure::kBehindCamera);
    }
  }
  const Eigen::Vector3d point = Refine(world_rays, *midpoint, options.max_iterations);
  if (!point.allFinite()) return fail(TriangulationFailure::kDegenerate);

  TriangulatedPoint result;
  result.point_in_world = point;
  std::vector<Eigen::Vector3d> to_point;
  double squared_sum = 0.0;
  for (const WorldRay& ray : world_rays) {
    const Eigen::Vector3d offset = point - ray.centre;
    if (!(ray.direction.dot(offset) > 0.0)) return fail(TriangulationFailure::kBehindCamera);
    const double error_deg = AngleDeg(ray.direction, offset);
    result.max_error_deg = std::max(result.max_error_deg, error_deg);
    squared_sum += error_deg * error_deg;
    to_point.push_back(offset);
  }
  result.rms_error_deg = std::sqrt(squared_sum / static_cast<double>(world_rays.size()));
  result.parallax_deg = MaxPairwiseAngleDeg(to_point);
  if (result.parallax_deg < options.min_parallax_deg) {
    return fail(TriangulationFailure::kLowParallax);
  }
  if (result.max_error_deg > options.max_error_deg) {
    return fail(TriangulationFailure::kLargeError);
  }
  return result;
}

}  // namespace mcoo
