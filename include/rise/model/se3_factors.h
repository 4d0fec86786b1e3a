// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_MODEL_SE3_FACTORS_H_
#define RISE_MODEL_SE3_FACTORS_H_

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "rise/core/se3.h"
#include "rise/model/factor.h"

namespace rise {

// Poses are Manifold::kSe3 blocks (w, t) (rise/core/se3.h), updated on the
// left, T <- Exp(xi) T. Residuals and Jacobians use the SE(3) tangent order
// (rotation, translation); so do the 6x6 square-root informations S (any
// matrix with S^T S = information; upper triangular is customary).

// Relative-pose measurement between poses i and j: measured T_ij ~ T_i^-1 T_j.
// Residual r = S Log(T_ij^-1 T_i^-1 T_j) (6, rotation first), over variables
// (pose_i, pose_j). With E = T_ij^-1 T_i^-1 T_j, T_j <- Exp(xi) T_j gives
// E Exp(Ad(T_j^-1) xi), so dr/dxi_j = S J_r^-1(Log E) Ad(T_j^-1) and
// dr/dxi_i = -dr/dxi_j (row-major 6x6 blocks). Returns false if an input or
// output is not finite.
class Se3BetweenFactor final : public Factor {
 public:
  Se3BetweenFactor(int pose_i, int pose_j, const Vector6d& measured, const Matrix6d& sqrt_information);
  bool Evaluate(const double* const* values, double* residual, double* const* jacobians) const override;
  const Vector6d& measured() const { return measured_; }
  const Matrix6d& sqrt_information() const { return sqrt_information_; }

 private:
  Vector6d measured_;
  Eigen::Quaterniond inverse_rotation_;  // T_meas^-1 as (q, t), composed without conversions.
  Eigen::Vector3d inverse_translation_;
  Matrix6d sqrt_information_;
};

// Absolute-pose measurement: r = S Log(T_meas^-1 T) over variable (pose), with
// dr/dxi = S J_r^-1(Log E) Ad(T^-1) (E = T_meas^-1 T). Returns false if an
// input or output is not finite.
class Se3PriorFactor final : public Factor {
 public:
  Se3PriorFactor(int pose, const Vector6d& measured, const Matrix6d& sqrt_information);
  bool Evaluate(const double* const* values, double* residual, double* const* jacobians) const override;
  const Vector6d& measured() const { return measured_; }
  const Matrix6d& sqrt_information() const { return sqrt_information_; }

 private:
  Vector6d measured_;
  Eigen::Quaterniond inverse_rotation_;  // T_meas^-1 as (q, t), composed without conversions.
  Eigen::Vector3d inverse_translation_;
  Matrix6d sqrt_information_;
};

// A camera's distance from a fixed point: r = w (|c - from| - distance), with
// c = -R^T t the centre of a cam_from_world pose, over variable (pose). Holds
// a reconstruction's scale, the gauge freedom that a constant first camera
// leaves (data never pull against it). w = weight / distance, so that `weight`
// whitened units cost a relative change of 1. False at c = from.
class CentreDistanceFactor final : public Factor {
 public:
  CentreDistanceFactor(int pose, const Eigen::Vector3d& from, double distance, double weight);
  bool Evaluate(const double* const* values, double* residual, double* const* jacobians) const override;

 private:
  Eigen::Vector3d from_;
  double distance_, weight_;
};

}  // namespace rise

#endif  // RISE_MODEL_SE3_FACTORS_H_
