// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_CORE_SO3_H_
#define RISE_CORE_SO3_H_

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace rise {

// Rotations are stored as angle-axis vectors w (|w| = angle in radians), as BAL
// and Ceres do. Tangent perturbations are on the left: R <- Exp(dw) * R, so that
// d(R X)/d(dw) = -[R X]x, the same at every rotation (no small-angle branch in
// Jacobians). Every function is exact within a few ulp at |w| -> 0 and |w| -> pi.

// The skew-symmetric matrix [w]x with [w]x v = w x v.
Eigen::Matrix3d Hat(const Eigen::Vector3d& w);

// Rodrigues' formula, with a Taylor branch below |w| = 1e-4 (error < 1e-17).
Eigen::Matrix3d AngleAxisToRotationMatrix(const Eigen::Vector3d& w);
Eigen::Quaterniond AngleAxisToQuaternion(const Eigen::Vector3d& w);
// Returns w with |w| in [0, pi]; robust near 0 and pi.
Eigen::Vector3d QuaternionToAngleAxis(const Eigen::Quaterniond& q);
Eigen::Vector3d RotationMatrixToAngleAxis(const Eigen::Matrix3d& R);

// Exp(dw) * Exp(w), returned as an angle-axis vector: the rotation's update rule.
Eigen::Vector3d LeftPlus(const Eigen::Vector3d& w, const Eigen::Vector3d& dw);

// Left Jacobian J_l(w): Exp(w + e) = Exp(J_l(w) e) * Exp(w) + O(|e|^2). Converts
// a left-tangent Jacobian into one for additive angle-axis changes (Ceres's).
Eigen::Matrix3d LeftJacobian(const Eigen::Vector3d& w);
// Inverse of LeftJacobian, for log-map Jacobians.
Eigen::Matrix3d LeftJacobianInverse(const Eigen::Vector3d& w);

}  // namespace rise

#endif  // RISE_CORE_SO3_H_
