// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_MODEL_PINHOLE_REPROJECTION_FACTOR_H_
#define RISE_MODEL_PINHOLE_REPROJECTION_FACTOR_H_

#include <Eigen/Core>

#include "rise/core/camera.h"  // PinholeIntrinsics, ProjectPinholeRadTan
#include "rise/model/factor.h"

namespace rise {

// Reprojection residual (u - observed) / sigma_px (whitened pixels) over
// variables (pose, intrinsics, point): the pose a Manifold::kSe3 world-to-camera
// block, the intrinsics a Euclidean 9-vector (shared by every view of one
// physical camera; hold it constant for a fixed calibration), the point a
// Euclidean 3-vector. Evaluate returns false for points behind the camera.
class PinholeReprojectionFactor final : public Factor {
 public:
  PinholeReprojectionFactor(int pose, int intrinsics, int point, const Eigen::Vector2d& observed_px, double sigma_px = 1.0);
  bool Evaluate(const double* const* values, double* residual, double* const* jacobians) const override;
  const Eigen::Vector2d& observed() const { return observed_; }

 private:
  Eigen::Vector2d observed_;
  double inv_sigma_;
};

}  // namespace rise

#endif  // RISE_MODEL_PINHOLE_REPROJECTION_FACTOR_H_
