// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_MODEL_EULER_POSE_FACTORS_H_
#define RISE_MODEL_EULER_POSE_FACTORS_H_

#include <Eigen/Core>

#include "rise/core/se3.h"
#include "rise/model/factor.h"

namespace rise {

// iSAM 1.6's pose parametrization, offered to test whether its early
// terminations (the paper's Table II) come from it: a pose is a
// Manifold::kEuclidean 6-vector (x, y, z, yaw, pitch, roll), updated
// additively, with R = Rz(yaw) Ry(pitch) Rx(roll) (RollPitchYawToRotationMatrix).
// At pitch = +-pi/2 the yaw and roll columns of any Jacobian become parallel
// (gimbal lock), so J^T J can be singular. rise's own poses are
// Manifold::kSe3 (Se3BetweenFactor), which has no such singularity: use this
// only to reproduce iSAM 1.6.

// (w, t) (rise/core/se3.h) <-> (x, y, z, yaw, pitch, roll). At gimbal lock
// the conversion to Euler angles sets roll = 0 (RotationMatrixToRollPitchYaw).
Vector6d EulerPoseFromSe3(const Vector6d& pose);
Vector6d Se3FromEulerPose(const Vector6d& xyzypr);
// b relative to a, a^-1 b, in (x, y, z, yaw, pitch, roll) (iSAM's Pose3d::ominus).
Vector6d EulerPoseBetween(const Vector6d& a, const Vector6d& b);

// Relative-pose measurement, as iSAM 1.6's Pose3d_Pose3d_Factor: predicted =
// T_i^-1 T_j in (x, y, z, yaw, pitch, roll); e = predicted - measured with the
// three angle differences wrapped to (-pi, pi]; r = S e. S is the square-root
// information in that same (x, y, z, yaw, pitch, roll) order (NOT rise's
// rotation-first SE(3) order). Variables (pose_i, pose_j), both
// Manifold::kEuclidean of dimension 6.
//
// Jacobians are central numerical differences, as iSAM 1.6 computes them for
// this factor: column k is (r(x + h e_k) - r(x - h e_k)) / (2 h) with
// h = 1e-6 max(1, |x_k|). Returns false if an input or output is not finite.
class EulerPose3BetweenFactor final : public Factor {
 public:
  EulerPose3BetweenFactor(int pose_i, int pose_j, const Vector6d& measured_xyzypr, const Matrix6d& sqrt_information);
  bool Evaluate(const double* const* values, double* residual, double* const* jacobians) const override;
  const Vector6d& measured() const { return measured_; }
  const Matrix6d& sqrt_information() const { return sqrt_information_; }

  // The whitened residual r = S e alone.
  Vector6d Residual(const Vector6d& pose_i, const Vector6d& pose_j) const;

 private:
  // e, the angle components wrapped to (-pi, pi] (what the differences use).
  Vector6d Error(const Vector6d& pose_i, const Vector6d& pose_j) const;

  Vector6d measured_;
  Matrix6d sqrt_information_;
};

}  // namespace rise

#endif  // RISE_MODEL_EULER_POSE_FACTORS_H_
