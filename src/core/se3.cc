// SPDX-License-Identifier: BSD-3-Clause
#include "rise/core/se3.h"

#include <cmath>

#include <Eigen/Geometry>

#include "rise/core/so3.h"

namespace rise {
namespace {

// Below this angle every coefficient comes from its Taylor series; above it
// the closed forms lose at most ~150x eps to cancellation (worst: the Q
// coefficient c3 at theta = 1), while the truncated series are exact to
// < 1e-18 everywhere below it (terms up to theta^16 / 20!).
constexpr double kSeriesAngle2 = 1.0;

// sum_{k=0}^{8} (-1)^k theta2^k / (2k + offset)!, offset in [2, 5]: the common
// form of (1 - cos)/theta^2 (offset 2), (theta - sin)/theta^3 (3),
// (theta^2/2 + cos - 1)/theta^4 (4) and (sin - theta + theta^3/6)/theta^5 (5).
double AlternatingSeries(double theta2, int offset) {
  // 1 / n! for n = 0..21.
  static constexpr double kInvFactorial[] = {1.0,
                                             1.0,
                                             1.0 / 2.0,
                                             1.0 / 6.0,
                                             1.0 / 24.0,
                                             1.0 / 120.0,
                                             1.0 / 720.0,
                                             1.0 / 5040.0,
                                             1.0 / 40320.0,
                                             1.0 / 362880.0,
                                             1.0 / 3628800.0,
                                             1.0 / 39916800.0,
                                             1.0 / 479001600.0,
                                             1.0 / 6227020800.0,
                                             1.0 / 87178291200.0,
                                             1.0 / 1307674368000.0,
                                             1.0 / 20922789888000.0,
                                             1.0 / 355687428096000.0,
                                             1.0 / 6402373705728000.0,
                                             1.0 / 121645100408832000.0,
                                             1.0 / 2432902008176640000.0,
                                             1.0 / 51090942171709440000.0};
  constexpr int kTerms = 9;
  double sum = 0.0;
  // Horner from the smallest term: no loss of the leading digits.
  for (int k = kTerms - 1; k >= 0; --k) {
    const double c = kInvFactorial[2 * k + offset];
    sum = (k % 2 == 0 ? c : -c) + theta2 * sum;
  }
  return sum;
}

// Barfoot's Q(rho, phi) (State Estimation for Robotics, eq. 7.86): the lower
// left block of the SE(3) left Jacobian in (rotation, translation) order.
Eigen::Matrix3d Q(const Eigen::Vector3d& phi, const Eigen::Vector3d& rho) {
  const double theta2 = phi.squaredNorm();
  double c1, c2, c3;
  if (theta2 < kSeriesAngle2) {
    c1 = AlternatingSeries(theta2, 3);  // (theta - sin) / theta^3.
    c2 = AlternatingSeries(theta2, 4);  // (theta^2/2 + cos - 1) / theta^4.
    // (2 theta - 3 sin + theta cos) / (2 theta^5) = (c2 - 3 (sin - theta + theta^3/6) / theta^5) / 2.
    c3 = 0.5 * (c2 - 3.0 * AlternatingSeries(theta2, 5));
  } else {
    const double theta = std::sqrt(theta2);
    const double sin_t = std::sin(theta);
    const double cos_t = std::cos(theta);
    const double s = std::sin(0.5 * theta);
    c1 = (theta - sin_t) / (theta2 * theta);
    c2 = (0.5 * theta2 - 2.0 * s * s) / (theta2 * theta2);
    c3 = (2.0 * theta - 3.0 * sin_t + theta * cos_t) / (2.0 * theta2 * theta2 * theta);
  }
  const Eigen::Matrix3d F = Hat(phi);
  const Eigen::Matrix3d P = Hat(rho);
  const Eigen::Matrix3d FP = F * P;
  const Eigen::Matrix3d PF = P * F;
  const Eigen::Matrix3d FPF = FP * F;
  return 0.5 * P + c1 * (FP + PF + FPF) + c2 * (F * FP + PF * F - 3.0 * FPF) + c3 * (FPF * F + F * FPF);
}

Eigen::Quaterniond RotationOf(const Vector6d& pose) { return AngleAxisToQuaternion(pose.head<3>()); }

Vector6d Pose(const Eigen::Vector3d& w, const Eigen::Vector3d& t) {
  Vector6d p;
  p << w, t;
  return p;
}

}  // namespace

Vector6d Se3Compose(const Vector6d& a, const Vector6d& b) {
  const Eigen::Quaterniond qa = RotationOf(a);
  // Quaternion products keep the composed rotation accurate near pi.
  return Pose(QuaternionToAngleAxis(qa * RotationOf(b)), qa * b.tail<3>() + a.tail<3>());
}

Vector6d Se3Inverse(const Vector6d& pose) {
  const Eigen::Vector3d w = -pose.head<3>();
  return Pose(w, -(AngleAxisToQuaternion(w) * pose.tail<3>()));
}

Eigen::Vector3d Se3Transform(const Vector6d& pose, const Eigen::Vector3d& x) {
  return AngleAxisToRotationMatrix(pose.head<3>()) * x + pose.tail<3>();
}

Eigen::Matrix4d Se3ToMatrix(const Vector6d& pose) {
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T.topLeftCorner<3, 3>() = AngleAxisToRotationMatrix(pose.head<3>());
  T.topRightCorner<3, 1>() = pose.tail<3>();
  return T;
}

Vector6d Se3Exp(const Vector6d& xi) {
  const Eigen::Vector3d phi = xi.head<3>();
  return Pose(phi, LeftJacobian(phi) * xi.tail<3>());
}

Vector6d Se3Log(const Vector6d& pose) {
  // Round trip through the quaternion: |phi| <= pi whatever |w| was.
  const Eigen::Vector3d phi = QuaternionToAngleAxis(RotationOf(pose));
  return Pose(phi, LeftJacobianInverse(phi) * pose.tail<3>());
}

Matrix6d Se3Adjoint(const Vector6d& pose) {
  const Eigen::Matrix3d R = AngleAxisToRotationMatrix(pose.head<3>());
  Matrix6d Ad;
  Ad.topLeftCorner<3, 3>() = R;
  Ad.topRightCorner<3, 3>().setZero();
  Ad.bottomLeftCorner<3, 3>() = Hat(pose.tail<3>()) * R;
  Ad.bottomRightCorner<3, 3>() = R;
  return Ad;
}

Matrix6d Se3LeftJacobian(const Vector6d& xi) {
  const Eigen::Matrix3d J = LeftJacobian(xi.head<3>());
  Matrix6d out;
  out.topLeftCorner<3, 3>() = J;
  out.topRightCorner<3, 3>().setZero();
  out.bottomLeftCorner<3, 3>() = Q(xi.head<3>(), xi.tail<3>());
  out.bottomRightCorner<3, 3>() = J;
  return out;
}

Matrix6d Se3LeftJacobianInverse(const Vector6d& xi) {
  const Eigen::Matrix3d J_inv = LeftJacobianInverse(xi.head<3>());
  Matrix6d out;
  out.topLeftCorner<3, 3>() = J_inv;
  out.topRightCorner<3, 3>().setZero();
  out.bottomLeftCorner<3, 3>() = -J_inv * Q(xi.head<3>(), xi.tail<3>()) * J_inv;
  out.bottomRightCorner<3, 3>() = J_inv;
  return out;
}

Matrix6d Se3RightJacobian(const Vector6d& xi) { return Se3LeftJacobian(-xi); }

Matrix6d Se3RightJacobianInverse(const Vector6d& xi) { return Se3LeftJacobianInverse(-xi); }

Eigen::Matrix3d RollPitchYawToRotationMatrix(double roll, double pitch, double yaw) {
  return (Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(pitch, Eigen::Vector3d::UnitY()) *
          Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitX()))
      .toRotationMatrix();
}

Eigen::Vector3d RotationMatrixToRollPitchYaw(const Eigen::Matrix3d& R) {
  // R = Rz(yaw) Ry(pitch) Rx(roll): first column (cy cp, sy cp, -sp), last row
  // (., cp sr, cp cr).
  const double cos_pitch = std::hypot(R(0, 0), R(1, 0));
  const double pitch = std::atan2(-R(2, 0), cos_pitch);
  if (cos_pitch < 1e-12) {
    // Gimbal lock: only yaw -/+ roll is defined; with roll = 0 the middle
    // column is (-sin(yaw), cos(yaw), 0) for either sign of pitch.
    return Eigen::Vector3d(0.0, pitch, std::atan2(-R(0, 1), R(1, 1)));
  }
  return Eigen::Vector3d(std::atan2(R(2, 1), R(2, 2)), pitch, std::atan2(R(1, 0), R(0, 0)));
}

}  // namespace rise
