#include "graph/geometry/rigid3.h"

#include <cmath>
#include <sstream>

namespace mcoo {

Eigen::Matrix4d Rigid3d::ToMatrix() const {
  Eigen::Matrix4d matrix = Eigen::Matrix4d::Identity();
  matrix.topLeftCorner<3, 3>() = rotation.toRotationMatrix();
  matrix.topRightCorner<3, 1>() = translation;
  return matrix;
}

Eigen::Matrix<double, 3, 4> Rigid3d::ToMatrix3x4() const { return ToMatrix().topRows<3>(); }

Rigid3d Rigid3d::Inverse() const {
  const Eigen::Quaterniond inverse_rotation = rotation.conjugate();
  return Rigid3d(inverse_rotation, -(inverse_rotation * translation));
}

std::optional<Rigid3d> Rigid3dFromMatrix(const Eigen::MatrixXd& matrix, std::string* error,
                                         double tolerance) {
  auto fail = [&](const std::string& why) -> std::optional<Rigid3d> {
    if (error != nullptr) *error = why;
    return std::nullopt;
  };
  if (!((matrix.rows() == 3 || matrix.rows() == 4) && matrix.cols() == 4)) {
    std::ostringstream why;
    why << "expected a 3x4 or 4x4 matrix, got " << matrix.rows() << "x" << matrix.cols();
    return fail(why.str());
  }
  if (!matrix.allFinite()) return fail("matrix has non-finite entries");
  if (matrix.rows() == 4) {
    const Eigen::RowVector4d last = matrix.row(3);
    if ((last - Eigen::RowVector4d(0, 0, 0, 1)).cwiseAbs().maxCoeff() > tolerance) {
      return fail("last row of a 4x4 transform must be [0, 0, 0, 1]");
    }
  }
  const Eigen::Matrix3d rotation = matrix.topLeftCorner<3, 3>();
  const double orthonormality_error =
      (rotation.transpose() * rotation - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  if (orthonormality_error > tolerance) {
    std::ostringstream why;
    why << "rotation block is not orthonormal (max |R^T R - I| = " << orthonormality_error
        << ", tolerance " << tolerance << ")";
    return fail(why.str());
  }
  if (rotation.determinant() < 0) return fail("rotation block has determinant -1 (a reflection)");
  return Rigid3d(Eigen::Quaterniond(rotation), matrix.topRightCorner<3, 1>());
}

double RotationAngle(const Eigen::Quaterniond& rotation) {
  const Eigen::Quaterniond q = rotation.normalized();
  const double w = std::min(1.0, std::abs(q.w()));
  return 2.0 * std::atan2(q.vec().norm(), w);
}

Eigen::Matrix3d LeftJacobianSo3(const Eigen::Vector3d& w) {
  const double theta2 = w.squaredNorm();
  const Eigen::Matrix3d skew = Skew(w);
  double first;   // (1 - cos t) / t^2
  double second;  // (t - sin t) / t^3
  if (theta2 < 1e-4) {
    // Series to t^4 (the next terms are below 1e-16 here), where the
    // closed forms lose digits to cancellation.
    first = 0.5 - theta2 / 24.0 + theta2 * theta2 / 720.0;
    second = 1.0 / 6.0 - theta2 / 120.0 + theta2 * theta2 / 5040.0;
  } else {
    const double theta = std::sqrt(theta2);
    const double half_sinc = std::sin(0.5 * theta) / (0.5 * theta);
    first = 0.5 * half_sinc * half_sinc;  // = (1 - cos t) / t^2, without the cancellation
    second = (theta - std::sin(theta)) / (theta2 * theta);
  }
  return Eigen::Matrix3d::Identity() + first * skew + second * skew * skew;
}

Sim3d Sim3d::Inverse() const {
  Sim3d inverse;
  inverse.scale = 1.0 / scale;
  inverse.rotation = rotation.conjugate();
  inverse.translation = -(inverse.scale * (inverse.rotation * translation));
  return inverse;
}

}  // namespace mcoo
