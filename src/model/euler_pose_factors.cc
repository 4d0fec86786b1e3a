// SPDX-License-Identifier: BSD-3-Clause
#include "rise/model/euler_pose_factors.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Geometry>

#include "rise/core/so3.h"

namespace rise {
namespace {

constexpr double kPi = 3.14159265358979323846;

// Wraps to (-pi, pi], as iSAM's standardRad.
double WrapAngle(double a) {
  if (!std::isfinite(a)) return a;
  a = std::fmod(a + kPi, 2.0 * kPi);
  if (a <= 0.0) a += 2.0 * kPi;
  return a - kPi;
}

Eigen::Matrix3d RotationOf(const Vector6d& xyzypr) {
  return RollPitchYawToRotationMatrix(xyzypr[5], xyzypr[4], xyzypr[3]);
}

}  // namespace

Vector6d EulerPoseFromSe3(const Vector6d& pose) {
  const Eigen::Vector3d rpy = RotationMatrixToRollPitchYaw(AngleAxisToRotationMatrix(pose.head<3>()));
  Vector6d out;
  out << pose.tail<3>(), rpy[2], rpy[1], rpy[0];
  return out;
}

Vector6d Se3FromEulerPose(const Vector6d& xyzypr) {
  Vector6d out;
  out << RotationMatrixToAngleAxis(RotationOf(xyzypr)), xyzypr.head<3>();
  return out;
}

Vector6d EulerPoseBetween(const Vector6d& a, const Vector6d& b) {
  const Eigen::Matrix3d Ra = RotationOf(a);
  const Eigen::Matrix3d R = Ra.transpose() * RotationOf(b);
  const Eigen::Vector3d t = Ra.transpose() * (b.head<3>() - a.head<3>());
  const Eigen::Vector3d rpy = RotationMatrixToRollPitchYaw(R);
  Vector6d out;
  out << t, rpy[2], rpy[1], rpy[0];
  return out;
}

EulerPose3BetweenFactor::EulerPose3BetweenFactor(int pose_i, int pose_j, const Vector6d& measured_xyzypr,
                                                 const Matrix6d& sqrt_information)
    : Factor(6, {pose_i, pose_j}), measured_(measured_xyzypr), sqrt_information_(sqrt_information) {}

// The unwhitened error e (angles wrapped).
Vector6d EulerPose3BetweenFactor::Error(const Vector6d& pose_i, const Vector6d& pose_j) const {
  Vector6d e = EulerPoseBetween(pose_i, pose_j) - measured_;
  for (int k = 3; k < 6; ++k) e[k] = WrapAngle(e[k]);
  return e;
}

Vector6d EulerPose3BetweenFactor::Residual(const Vector6d& pose_i, const Vector6d& pose_j) const {
  return sqrt_information_ * Error(pose_i, pose_j);
}

bool EulerPose3BetweenFactor::Evaluate(const double* const* values, double* residual, double* const* jacobians) const {
  Vector6d x[2] = {Eigen::Map<const Vector6d>(values[0]), Eigen::Map<const Vector6d>(values[1])};
  if (!x[0].allFinite() || !x[1].allFinite()) return false;
  const Vector6d r = sqrt_information_ * Error(x[0], x[1]);
  Eigen::Map<Vector6d> out(residual);
  out = r;
  if (!r.allFinite()) return false;
  if (jacobians == nullptr) return true;
  for (int j = 0; j < 2; ++j) {
    if (jacobians[j] == nullptr) continue;
    Eigen::Map<Eigen::Matrix<double, 6, 6, Eigen::RowMajor>> J(jacobians[j]);
    for (int k = 0; k < 6; ++k) {
      const double xk = x[j][k];
      const double h = 1e-6 * std::max(1.0, std::abs(xk));
      x[j][k] = xk + h;
      const Vector6d plus = Error(x[0], x[1]);
      x[j][k] = xk - h;
      const Vector6d minus = Error(x[0], x[1]);
      x[j][k] = xk;
      Vector6d d = plus - minus;
      // Angle errors near +-pi: the two sides may wrap differently.
      for (int a = 3; a < 6; ++a) d[a] = WrapAngle(d[a]);
      J.col(k) = sqrt_information_ * d / (2.0 * h);
    }
    if (!J.allFinite()) return false;
  }
  return true;
}

}  // namespace rise
