#pragma once

#include <optional>
#include <string>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace mcoo {

// A rigid transform b_from_a: maps points in frame a to frame b,
// x_b = rotation * x_a + translation. Name variables after the frames they
// connect (body_from_cam, world_from_body).
struct Rigid3d {
  Eigen::Quaterniond rotation = Eigen::Quaterniond::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();

  Rigid3d() = default;
  Rigid3d(const Eigen::Quaterniond& rotation_in, const Eigen::Vector3d& translation_in)
      : rotation(rotation_in.normalized()), translation(translation_in) {}

  static Rigid3d Identity() { return Rigid3d(); }

  // The 4x4 homogeneous matrix.
  Eigen::Matrix4d ToMatrix() const;
  // The 3x4 [R|t] matrix.
  Eigen::Matrix<double, 3, 4> ToMatrix3x4() const;

  Rigid3d Inverse() const;
  Eigen::Vector3d operator*(const Eigen::Vector3d& point) const {
    return rotation * point + translation;
  }
  Rigid3d operator*(const Rigid3d& other) const {
    return Rigid3d(rotation * other.rotation, rotation * other.translation + translation);
  }
};

// A vector that can stand for a direction: finite, with a length in
// [1e-100, 1e100], so that normalizing it (which squares the entries)
// neither underflows to zero nor overflows.
inline bool IsUsableDirection(const Eigen::Vector3d& v) {
  if (!v.allFinite()) return false;
  const double length = v.stableNorm();
  return length >= 1e-100 && length <= 1e100;
}

// Builds a transform from a 3x4 or 4x4 matrix. Returns an explanation in
// `error` and nullopt when the rotation block is not orthonormal with
// determinant +1 (within `tolerance`), the last row of a 4x4 is not [0 0 0 1],
// or any entry is not finite.
std::optional<Rigid3d> Rigid3dFromMatrix(const Eigen::MatrixXd& matrix, std::string* error,
                                         double tolerance = 1e-6);

// Rotation angle of a transform in radians, in [0, pi].
double RotationAngle(const Eigen::Quaterniond& rotation);

// [v]x, the matrix of the cross product with v.
inline Eigen::Matrix3d Skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d m;
  m << 0.0, -v.z(), v.y(), v.z(), 0.0, -v.x(), -v.y(), v.x(), 0.0;
  return m;
}

// The left Jacobian of SO(3) at angle-axis w: Exp(w + dw) = Exp(J dw) Exp(w)
// to first order, J = I + (1 - cos t)/t^2 [w]x + (t - sin t)/t^3 [w]x^2.
Eigen::Matrix3d LeftJacobianSo3(const Eigen::Vector3d& w);

// A similarity transform b_from_a: x_b = scale * rotation * x_a + translation.
struct Sim3d {
  double scale = 1.0;
  Eigen::Quaterniond rotation = Eigen::Quaterniond::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();

  Eigen::Vector3d operator*(const Eigen::Vector3d& point) const {
    return scale * (rotation * point) + translation;
  }
  // Applies the similarity to a pose world_from_x: rotates, scales the position.
  Rigid3d operator*(const Rigid3d& pose) const {
    return Rigid3d(rotation * pose.rotation, (*this) * pose.translation);
  }
  Sim3d Inverse() const;
};

}  // namespace mcoo
