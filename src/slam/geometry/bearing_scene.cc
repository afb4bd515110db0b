#include "slam/geometry/bearing_scene.h"

#include <cmath>

#include <Eigen/Geometry>

#include "slam/geometry/bearing_residual.h"

namespace mcoo {

namespace {
constexpr double kPi = 3.14159265358979323846;
}  // namespace

Eigen::Quaterniond LookRotation(const Eigen::Vector3d& forward, const Eigen::Vector3d& down) {
  const Eigen::Vector3d z = forward.normalized();
  const Eigen::Vector3d y = (down - down.dot(z) * z).normalized();
  Eigen::Matrix3d parent_from_cam;
  parent_from_cam.col(0) = y.cross(z);
  parent_from_cam.col(1) = y;
  parent_from_cam.col(2) = z;
  return Eigen::Quaterniond(parent_from_cam).normalized();
}

std::vector<Rigid3d> SurroundRigBodyFromCam(int cameras, double radius_m, double height_m) {
  std::vector<Rigid3d> body_from_cam;
  for (int index = 0; index < cameras; ++index) {
    const double yaw = 2.0 * kPi * index / cameras;
    const Eigen::Vector3d forward(std::cos(yaw), std::sin(yaw), 0.0);
    body_from_cam.emplace_back(LookRotation(forward, -Eigen::Vector3d::UnitZ()),
                               radius_m * forward + height_m * Eigen::Vector3d::UnitZ());
  }
  return body_from_cam;
}

Eigen::Vector3d PerturbBearing(const Eigen::Vector3d& bearing, double sigma_rad,
                               std::mt19937_64* rng) {
  std::normal_distribution<double> normal(0.0, sigma_rad);
  const Eigen::Matrix<double, 3, 2> basis = TangentBasis(bearing);
  const Eigen::Vector2d tangent(normal(*rng), normal(*rng));
  const double angle = tangent.norm();
  const Eigen::Vector3d unit = bearing.normalized();
  if (angle < 1e-300) return unit;
  const Eigen::Vector3d towards = basis * (tangent / angle);
  return (std::cos(angle) * unit + std::sin(angle) * towards).normalized();
}

Eigen::Vector3d RandomUnitVector(std::mt19937_64* rng) {
  std::normal_distribution<double> normal(0.0, 1.0);
  for (;;) {
    const Eigen::Vector3d v(normal(*rng), normal(*rng), normal(*rng));
    if (v.norm() > 1e-6) return v.normalized();
  }
}

Rigid3d RandomRigid(double angle_rad, double translation_m, std::mt19937_64* rng) {
  const Eigen::Vector3d axis = RandomUnitVector(rng);
  const Eigen::Vector3d direction = RandomUnitVector(rng);
  return Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(angle_rad, axis)), translation_m * direction);
}

std::vector<Eigen::Vector3d> RandomPointsInShell(const Eigen::Vector3d& centre, double min_radius_m,
                                                 double max_radius_m, int count,
                                                 std::mt19937_64* rng) {
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  const double inner = min_radius_m * min_radius_m * min_radius_m;
  const double outer = max_radius_m * max_radius_m * max_radius_m;
  std::vector<Eigen::Vector3d> points;
  points.reserve(count);
  for (int index = 0; index < count; ++index) {
    const Eigen::Vector3d direction = RandomUnitVector(rng);
    const double radius = std::cbrt(inner + (outer - inner) * uniform(*rng));
    points.push_back(centre + radius * direction);
  }
  return points;
}

std::vector<CameraView> ViewsOfPoint(const std::vector<Rigid3d>& body_from_cam,
                                     const Rigid3d& world_from_body,
                                     const Eigen::Vector3d& point_in_world,
                                     double max_incidence_deg) {
  std::vector<CameraView> views;
  const Eigen::Vector3d point_in_body = world_from_body.Inverse() * point_in_world;
  for (size_t camera = 0; camera < body_from_cam.size(); ++camera) {
    const Eigen::Vector3d point_in_cam = body_from_cam[camera].Inverse() * point_in_body;
    if (!(point_in_cam.norm() > 1e-9)) continue;
    if (AngleDeg(Eigen::Vector3d::UnitZ(), point_in_cam) > max_incidence_deg) continue;
    views.push_back(CameraView{static_cast<int>(camera), point_in_cam.normalized()});
  }
  return views;
}

}  // namespace mcoo
