// SPDX-License-Identifier: BSD-3-Clause
#include "rise/model/se3_factors.h"

#include <cmath>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "rise/core/check.h"
#include "rise/core/so3.h"

namespace rise {
namespace {

using Jacobian = Eigen::Matrix<double, 6, 6, Eigen::RowMajor>;

bool AllFinite(const double* x, int n) {
  for (int i = 0; i < n; ++i) {
    if (!std::isfinite(x[i])) return false;
  }
  return true;
}

// Log of the rigid motion (q, t), |phi| <= pi. The residuals are composed
// as quaternions and converted once: a proposal evaluates thousands of these
// per update, and each angle-axis round trip costs a sincos or an atan2.
Vector6d LogOf(const Eigen::Quaterniond& q, const Eigen::Vector3d& t) {
  const Eigen::Vector3d phi = QuaternionToAngleAxis(q);
  Vector6d e;
  e << phi, LeftJacobianInverse(phi) * t;
  return e;
}

// r = S e (e = Log E) and, if wanted, d = S J_r^-1(e) Ad(T^-1), the Jacobian
// for E <- E Exp(Ad(T^-1) xi), i.e. T <- Exp(xi) T with T the right-most factor of E.
bool ResidualAndJacobian(const Matrix6d& S, const Vector6d& e, const Vector6d& T, double* residual, Jacobian* d) {
  Eigen::Map<Vector6d> r(residual);
  r = S * e;
  if (!AllFinite(residual, 6)) return false;
  if (d != nullptr) {
    *d = S * Se3RightJacobianInverse(e) * Se3Adjoint(Se3Inverse(T));
    if (!AllFinite(d->data(), 36)) return false;
  }
  return true;
}

}  // namespace

Se3BetweenFactor::Se3BetweenFactor(int pose_i, int pose_j, const Vector6d& measured, const Matrix6d& sqrt_information)
    : Factor(6, {pose_i, pose_j}),
      measured_(measured),
      inverse_rotation_(AngleAxisToQuaternion(measured.head<3>()).conjugate()),
      inverse_translation_(-(inverse_rotation_ * measured.tail<3>())),
      sqrt_information_(sqrt_information) {}

bool Se3BetweenFactor::Evaluate(const double* const* values, double* residual, double* const* jacobians) const {
  if (!AllFinite(values[0], 6) || !AllFinite(values[1], 6)) return false;
  const Eigen::Map<const Vector6d> T_i(values[0]);
  const Eigen::Map<const Vector6d> T_j(values[1]);
  // E = T_ij^-1 T_i^-1 T_j = (q_m q_i^* q_j, q_m q_i^* (t_j - t_i) + t_m).
  const Eigen::Quaterniond qi_inverse = AngleAxisToQuaternion(T_i.head<3>()).conjugate();
  const Eigen::Quaterniond q = inverse_rotation_ * (qi_inverse * AngleAxisToQuaternion(T_j.head<3>()));
  const Eigen::Vector3d t = inverse_rotation_ * (qi_inverse * (T_j.tail<3>() - T_i.tail<3>())) + inverse_translation_;
  const Vector6d e = LogOf(q, t);
  double* dres_dpose_i = jacobians != nullptr ? jacobians[0] : nullptr;
  double* dres_dpose_j = jacobians != nullptr ? jacobians[1] : nullptr;
  if (dres_dpose_i == nullptr && dres_dpose_j == nullptr) {
    return ResidualAndJacobian(sqrt_information_, e, T_j, residual, nullptr);
  }
  Jacobian d;
  if (!ResidualAndJacobian(sqrt_information_, e, T_j, residual, &d)) return false;
  // T_i <- Exp(xi) T_i turns T_i^-1 into T_i^-1 Exp(-xi): E Exp(-Ad(T_j^-1) xi).
  if (dres_dpose_i != nullptr) Eigen::Map<Jacobian>{dres_dpose_i} = -d;
  if (dres_dpose_j != nullptr) Eigen::Map<Jacobian>{dres_dpose_j} = d;
  return true;
}

Se3PriorFactor::Se3PriorFactor(int pose, const Vector6d& measured, const Matrix6d& sqrt_information)
    : Factor(6, {pose}),
      measured_(measured),
      inverse_rotation_(AngleAxisToQuaternion(measured.head<3>()).conjugate()),
      inverse_translation_(-(inverse_rotation_ * measured.tail<3>())),
      sqrt_information_(sqrt_information) {}

bool Se3PriorFactor::Evaluate(const double* const* values, double* residual, double* const* jacobians) const {
  if (!AllFinite(values[0], 6)) return false;
  const Eigen::Map<const Vector6d> T(values[0]);
  const Eigen::Quaterniond q = inverse_rotation_ * AngleAxisToQuaternion(T.head<3>());
  const Vector6d e = LogOf(q, inverse_rotation_ * T.tail<3>() + inverse_translation_);
  double* dres_dpose = jacobians != nullptr ? jacobians[0] : nullptr;
  if (dres_dpose == nullptr) return ResidualAndJacobian(sqrt_information_, e, T, residual, nullptr);
  Jacobian d;
  if (!ResidualAndJacobian(sqrt_information_, e, T, residual, &d)) return false;
  Eigen::Map<Jacobian>{dres_dpose} = d;
  return true;
}

CentreDistanceFactor::CentreDistanceFactor(int pose, const Eigen::Vector3d& from, double distance, double weight)
    : Factor(1, {pose}), from_(from), distance_(distance), weight_(weight / distance) {
  RISE_CHECK(distance > 0.0 && weight > 0.0) << "CentreDistanceFactor: distance and weight must be > 0";
}

bool CentreDistanceFactor::Evaluate(const double* const* values, double* residual, double* const* jacobians) const {
  const Eigen::Map<const Vector6d> T(values[0]);
  const Eigen::Matrix3d R = AngleAxisToRotationMatrix(T.head<3>());
  const Eigen::Vector3d d = -R.transpose() * T.tail<3>() - from_;
  const double n = d.norm();
  if (!(n > 0.0) || !std::isfinite(n)) return false;
  residual[0] = weight_ * (n - distance_);
  if (jacobians != nullptr && jacobians[0] != nullptr) {
    // T <- Exp(dw, dt) T moves the centre by -R^T dt to first order, not with dw.
    const Eigen::Vector3d g = -(weight_ / n) * (R * d);
    for (int i = 0; i < 3; ++i) jacobians[0][i] = 0.0, jacobians[0][3 + i] = g[i];
  }
  return true;
}

}  // namespace rise
