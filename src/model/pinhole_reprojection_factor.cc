// SPDX-License-Identifier: BSD-3-Clause
#include "rise/model/pinhole_reprojection_factor.h"

#include "rise/core/check.h"

namespace rise {

PinholeReprojectionFactor::PinholeReprojectionFactor(
    int pose, int intrinsics, int point, const Eigen::Vector2d& observed_px, double sigma_px)
    : Factor(2, {pose, intrinsics, point}), observed_(observed_px), inv_sigma_(1.0 / sigma_px) {
  RISE_CHECK(sigma_px > 0.0) << "PinholeReprojectionFactor: sigma_px = " << sigma_px << " must be > 0";
}

bool PinholeReprojectionFactor::Evaluate(const double* const* values, double* residual, double* const* jacobians) const {
  double* dpose = jacobians != nullptr ? jacobians[0] : nullptr;
  double* dintrinsics = jacobians != nullptr ? jacobians[1] : nullptr;
  double* dpoint = jacobians != nullptr ? jacobians[2] : nullptr;
  double u[2];
  if (!ProjectPinholeRadTan(values[0], values[1], values[2], u, dpose, dintrinsics, dpoint)) return false;
  residual[0] = (u[0] - observed_.x()) * inv_sigma_;
  residual[1] = (u[1] - observed_.y()) * inv_sigma_;
  if (inv_sigma_ != 1.0) {
    if (dpose != nullptr) for (int i = 0; i < 12; ++i) dpose[i] *= inv_sigma_;
    if (dintrinsics != nullptr) for (int i = 0; i < 18; ++i) dintrinsics[i] *= inv_sigma_;
    if (dpoint != nullptr) for (int i = 0; i < 6; ++i) dpoint[i] *= inv_sigma_;
  }
  return true;
}

}  // namespace rise
