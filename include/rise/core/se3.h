// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_CORE_SE3_H_
#define RISE_CORE_SE3_H_

#include <Eigen/Core>

namespace rise {

// Rigid transforms T = (R, t), x_world = R x_body + t, stored as 6 numbers
// (w, t): w the angle-axis vector of R (rise/core/so3.h), then t. This is the
// parameter block of Manifold::kSe3.
//
// SE(3) TANGENT ORDER IS (ROTATION, TRANSLATION): a twist xi = (phi, rho), and
// every 6x6 matrix below (adjoint, Jacobians, square-root informations) uses
// that order. Exp(xi) = (Exp(phi), J_l(phi) rho) with J_l the SO(3) left
// Jacobian, the usual SE(3) exponential (Barfoot, "State Estimation for
// Robotics", Sec. 7.1.3, with the blocks swapped to rotation first).
// Perturbations are on the left: T <- Exp(xi) T, which is Problem::Plus for
// Manifold::kSe3.
//
// All functions are exact closed forms with series branches near zero angle
// that keep full double accuracy on both sides of the switch.
using Vector6d = Eigen::Matrix<double, 6, 1>;
using Matrix6d = Eigen::Matrix<double, 6, 6>;

// a * b (apply b, then a).
Vector6d Se3Compose(const Vector6d& a, const Vector6d& b);
// T^-1 = (R^T, -R^T t).
Vector6d Se3Inverse(const Vector6d& pose);
// R x + t.
Eigen::Vector3d Se3Transform(const Vector6d& pose, const Eigen::Vector3d& x);
// The 4x4 homogeneous matrix [R t; 0 1].
Eigen::Matrix4d Se3ToMatrix(const Vector6d& pose);

// The pose (w, t) = (phi, J_l(phi) rho) of Exp(xi), xi = (phi, rho).
Vector6d Se3Exp(const Vector6d& xi);
// The inverse of Se3Exp: xi = (phi, J_l(phi)^-1 t) with |phi| in [0, pi] (the
// rotation is normalized first, so any w, even |w| > pi, is accepted). At
// |phi| = pi the sign of phi is ambiguous; either choice satisfies Exp(Log T) = T.
Vector6d Se3Log(const Vector6d& pose);

// Ad_T with T Exp(xi) T^-1 = Exp(Ad_T xi): [R 0; [t]x R R] in (rotation,
// translation) order.
Matrix6d Se3Adjoint(const Vector6d& pose);

// Left Jacobian J_l(xi): Exp(xi + e) = Exp(J_l(xi) e) Exp(xi) + O(|e|^2), in
// (rotation, translation) order: [J 0; Q J] with J the SO(3) left Jacobian of
// phi and Q Barfoot's Q(rho, phi) (eq. 7.86).
Matrix6d Se3LeftJacobian(const Vector6d& xi);
// [J^-1 0; -J^-1 Q J^-1 J^-1].
Matrix6d Se3LeftJacobianInverse(const Vector6d& xi);
// Right Jacobian J_r(xi) = J_l(-xi): Exp(xi + e) = Exp(xi) Exp(J_r(xi) e).
Matrix6d Se3RightJacobian(const Vector6d& xi);
// J_r(xi)^-1: Log(Exp(xi) Exp(e)) = xi + J_r(xi)^-1 e + O(|e|^2).
Matrix6d Se3RightJacobianInverse(const Vector6d& xi);

// Roll, pitch, yaw (radians) in the TORO / iSAM convention
// R = Rz(yaw) * Ry(pitch) * Rx(roll): roll about x, pitch about y, yaw about z.
Eigen::Matrix3d RollPitchYawToRotationMatrix(double roll, double pitch, double yaw);
// (roll, pitch, yaw) with pitch in [-pi/2, pi/2] and roll, yaw in (-pi, pi].
// At gimbal lock (|pitch| = pi/2) roll is set to 0 and yaw takes the rest.
Eigen::Vector3d RotationMatrixToRollPitchYaw(const Eigen::Matrix3d& R);

}  // namespace rise

#endif  // RISE_CORE_SE3_H_
