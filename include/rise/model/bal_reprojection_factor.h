// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_MODEL_BAL_REPROJECTION_FACTOR_H_
#define RISE_MODEL_BAL_REPROJECTION_FACTOR_H_

#include <Eigen/Core>

#include "rise/model/factor.h"

namespace rise {

// Reprojection of a point into a BAL camera (rise/core/camera.h): residual
// (u - observed) / sigma in whitened pixels, over variables (camera, point).
// Jacobians are analytic: camera tangent (dw left, t, f, k1, k2), point (world).
// Points behind the camera keep BAL's projection (no zeroed residuals).
class BalReprojectionFactor final : public Factor {
 public:
  BalReprojectionFactor(int camera, int point, const Eigen::Vector2d& observed, double sigma_px = 1.0);
  bool Evaluate(const double* const* values, double* residual, double* const* jacobians) const override;
  const Eigen::Vector2d& observed() const { return observed_; }

 private:
  Eigen::Vector2d observed_;
  double inv_sigma_;
};

}  // namespace rise

#endif  // RISE_MODEL_BAL_REPROJECTION_FACTOR_H_
