// SPDX-License-Identifier: BSD-3-Clause
#include "rise/model/bal_reprojection_factor.h"

#include "rise/core/camera.h"

namespace rise {

BalReprojectionFactor::BalReprojectionFactor(int camera, int point, const Eigen::Vector2d& observed, double sigma_px)
    : Factor(2, {camera, point}), observed_(observed), inv_sigma_(1.0 / sigma_px) {}

bool BalReprojectionFactor::Evaluate(const double* const* values, double* residual, double* const* jacobians) const {
  double* dcam = jacobians != nullptr ? jacobians[0] : nullptr;
  double* dpoint = jacobians != nullptr ? jacobians[1] : nullptr;
  double u[2];
  if (!ProjectBal(values[0], values[1], u, dcam, dpoint)) return false;
  residual[0] = (u[0] - observed_.x()) * inv_sigma_;
  residual[1] = (u[1] - observed_.y()) * inv_sigma_;
  if (inv_sigma_ != 1.0) {
    if (dcam != nullptr) for (int i = 0; i < 18; ++i) dcam[i] *= inv_sigma_;
    if (dpoint != nullptr) for (int i = 0; i < 6; ++i) dpoint[i] *= inv_sigma_;
  }
  return true;
}

}  // namespace rise
