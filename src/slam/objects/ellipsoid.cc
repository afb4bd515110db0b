#include "slam/objects/ellipsoid.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Eigenvalues>

namespace mcoo::objects {
namespace {

constexpr double kPi = 3.14159265358979323846;

// |first and second| measured by chords of `first` (see the header): the
// volume of `first` times the fraction of its chord length inside `second`.
double IntersectionFromChords(const Ellipsoid& first, const Ellipsoid& second, int samples) {
  const Eigen::Matrix3d first_rotation = first.rotation.normalized().toRotationMatrix();
  // second's normalized frame: q = M (x - c), inside when |q| <= 1.
  const Eigen::Matrix3d to_second = second.semi_axes.cwiseInverse().asDiagonal() *
                                    second.rotation.normalized().toRotationMatrix().transpose();
  const Eigen::Vector3d chord_direction = first_rotation.col(2) * first.semi_axes.z();
  const Eigen::Vector3d e = to_second * chord_direction;
  const double ee = e.squaredNorm();
  // Sunflower (Vogel) points: area-uniform and low-discrepancy on the disk.
  const double golden_angle = kPi * (3.0 - std::sqrt(5.0));
  double inside = 0.0;
  double total = 0.0;
  for (int i = 0; i < samples; ++i) {
    const double radius = std::sqrt((i + 0.5) / samples);
    const double angle = golden_angle * i;
    const double u = radius * std::cos(angle);
    const double v = radius * std::sin(angle);
    const double half = std::sqrt(std::max(0.0, 1.0 - u * u - v * v));
    total += 2.0 * half;
    // The chord {base + t * chord_direction, |t| <= half} of `first`.
    const Eigen::Vector3d base =
        first.center +
        first_rotation * Eigen::Vector3d(first.semi_axes.x() * u, first.semi_axes.y() * v, 0.0);
    const Eigen::Vector3d q0 = to_second * (base - second.center);
    const double b = q0.dot(e);
    const double discriminant = b * b - ee * (q0.squaredNorm() - 1.0);
    if (discriminant <= 0.0) continue;
    const double root = std::sqrt(discriminant);
    const double t_low = std::max(-half, (-b - root) / ee);
    const double t_high = std::min(half, (-b + root) / ee);
    if (t_high > t_low) inside += t_high - t_low;
  }
  return total > 0.0 ? first.Volume() * inside / total : 0.0;
}

}  // namespace

double Ellipsoid::Volume() const { return 4.0 / 3.0 * kPi * semi_axes.prod(); }

bool Ellipsoid::Valid() const {
  return center.allFinite() && semi_axes.allFinite() && (semi_axes.array() > 0.0).all() &&
         rotation.coeffs().allFinite() && rotation.norm() > 0.0;
}

bool Ellipsoid::Contains(const Eigen::Vector3d& point) const {
  const Eigen::Vector3d local = rotation.conjugate() * (point - center);
  return local.cwiseQuotient(semi_axes).squaredNorm() <= 1.0;
}

Eigen::Matrix4d EllipsoidToDualQuadric(const Ellipsoid& ellipsoid) {
  const Eigen::Matrix3d r = ellipsoid.rotation.normalized().toRotationMatrix();
  const Eigen::Matrix3d shape = r * ellipsoid.semi_axes.cwiseAbs2().asDiagonal() * r.transpose();
  const Eigen::Vector3d& c = ellipsoid.center;
  Eigen::Matrix4d dual = Eigen::Matrix4d::Zero();
  dual.topLeftCorner<3, 3>() = shape - c * c.transpose();
  dual.topRightCorner<3, 1>() = -c;
  dual.bottomLeftCorner<1, 3>() = -c.transpose();
  dual(3, 3) = -1.0;
  return dual;
}

std::optional<Ellipsoid> DualQuadricToEllipsoid(const Eigen::Matrix4d& dual_quadric) {
  if (!dual_quadric.allFinite() || dual_quadric(3, 3) == 0.0) return std::nullopt;
  Eigen::Matrix4d q = dual_quadric / -dual_quadric(3, 3);
  q = 0.5 * (q + q.transpose()).eval();
  Ellipsoid ellipsoid;
  ellipsoid.center = -q.topRightCorner<3, 1>();
  const Eigen::Matrix3d shape =
      q.topLeftCorner<3, 3>() + ellipsoid.center * ellipsoid.center.transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(shape);
  if (eig.info() != Eigen::Success || !(eig.eigenvalues()[0] > 0.0)) return std::nullopt;
  // Largest axis first, as a right-handed frame.
  Eigen::Matrix3d axes;
  axes.col(0) = eig.eigenvectors().col(2);
  axes.col(1) = eig.eigenvectors().col(1);
  axes.col(2) = axes.col(0).cross(axes.col(1));
  ellipsoid.semi_axes =
      Eigen::Vector3d(std::sqrt(eig.eigenvalues()[2]), std::sqrt(eig.eigenvalues()[1]),
                      std::sqrt(eig.eigenvalues()[0]));
  ellipsoid.rotation = Eigen::Quaterniond(axes).normalized();
  return ellipsoid;
}

std::optional<Eigen::Vector2d> LocalPlane::Project(const Eigen::Vector3d& point_in_world,
                                                   double min_z) const {
  const Eigen::Vector3d p = plane_from_world * point_in_world;
  if (!(p.z() > min_z)) return std::nullopt;
  return Eigen::Vector2d(p.x() / p.z(), p.y() / p.z());
}

Eigen::Quaterniond PlaneFromCamRotation(const Eigen::Vector3d& axis_in_cam,
                                        const std::optional<Eigen::Vector3d>& down_in_cam) {
  const Eigen::Vector3d z = axis_in_cam.normalized();
  Eigen::Matrix3d cam_from_plane;
  if (down_in_cam) {
    // y: down made orthogonal to z (0.1: sin of about 6 degrees).
    const Eigen::Vector3d down = down_in_cam->normalized();
    const Eigen::Vector3d y = down - down.dot(z) * z;
    if (y.norm() > 0.1) {
      cam_from_plane << y.normalized().cross(z), y.normalized(), z;
      return Eigen::Quaterniond(cam_from_plane.transpose()).normalized();
    }
  }
  // x: the camera's x made orthogonal to z; the camera's y when x is parallel.
  Eigen::Vector3d x = Eigen::Vector3d::UnitX() - z.x() * z;
  if (x.norm() < 1e-6) x = Eigen::Vector3d::UnitY() - z.y() * z;
  x.normalize();
  const Eigen::Vector3d y = z.cross(x);
  cam_from_plane << x, y, z;
  return Eigen::Quaterniond(cam_from_plane.transpose()).normalized();
}

LocalPlane MakeLocalPlane(const Rigid3d& world_from_cam, const Eigen::Vector3d& axis_in_cam) {
  const Rigid3d plane_from_cam(PlaneFromCamRotation(axis_in_cam), Eigen::Vector3d::Zero());
  LocalPlane plane;
  plane.plane_from_world = plane_from_cam * world_from_cam.Inverse();
  return plane;
}

std::optional<Eigen::Matrix3d> ProjectEllipsoidDualConic(const Ellipsoid& ellipsoid,
                                                         const LocalPlane& plane) {
  const Eigen::Matrix<double, 3, 4> p = plane.ProjectionMatrix();
  const Eigen::Matrix3d dual = p * EllipsoidToDualQuadric(ellipsoid) * p.transpose();
  // With Q*(3,3) = -1, C*(2,2) = sigma_z^2 - z_c^2: negative exactly when the
  // ellipsoid lies entirely on one side of the plane z = 0 through the camera.
  // The projective algebra cannot tell front from back: check the centre's depth.
  if (!(dual(2, 2) < 0.0) || !((plane.plane_from_world * ellipsoid.center).z() > 0.0)) {
    return std::nullopt;
  }
  return Eigen::Matrix3d(dual / -dual(2, 2));
}

std::optional<Ellipse2d> ProjectEllipsoid(const Ellipsoid& ellipsoid, const LocalPlane& plane) {
  const std::optional<Eigen::Matrix3d> dual = ProjectEllipsoidDualConic(ellipsoid, plane);
  if (!dual) return std::nullopt;
  return DualConicToEllipse(*dual);
}

double EllipsoidIoU(const Ellipsoid& first, const Ellipsoid& second, int samples) {
  if (!first.Valid() || !second.Valid()) return 0.0;
  samples = std::max(samples, 1);
  if ((first.center - second.center).norm() >
      first.semi_axes.maxCoeff() + second.semi_axes.maxCoeff()) {
    return 0.0;
  }
  const double v1 = first.Volume();
  const double v2 = second.Volume();
  // Chords of the smaller ellipsoid: when it lies inside the other every
  // chord is fully inside and the ratio is exactly 1.
  double intersection = 0.0;
  if (v1 < v2) {
    intersection = IntersectionFromChords(first, second, samples);
  } else if (v2 < v1) {
    intersection = IntersectionFromChords(second, first, samples);
  } else {
    intersection = 0.5 * (IntersectionFromChords(first, second, samples) +
                          IntersectionFromChords(second, first, samples));
  }
  intersection = std::clamp(intersection, 0.0, std::min(v1, v2));
  return std::clamp(intersection / (v1 + v2 - intersection), 0.0, 1.0);
}

}  // namespace mcoo::objects
