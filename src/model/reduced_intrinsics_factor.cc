// SPDX-License-Identifier: BSD-3-Clause
#include "rise/model/reduced_intrinsics_factor.h"

namespace rise {

ReducedIntrinsicsReprojectionFactor::ReducedIntrinsicsReprojectionFactor(
    int pose, int refined, int point, const PinholeIntrinsics& base, bool radial, const Eigen::Vector2d& observed)
    : Factor(2, {pose, refined, point}), base_(base), radial_(radial), observed_(observed) {}

bool ReducedIntrinsicsReprojectionFactor::Evaluate(const double* const* values,
                                                   double* residual,
                                                   double* const* jacobians) const {
  PinholeIntrinsics K = base_;
  Expand(values[1], base_, radial_, &K);
  double J_intr[18];
  double* dintr = jacobians != nullptr && jacobians[1] != nullptr ? J_intr : nullptr;
  double u[2];
  if (!ProjectPinholeRadTan(values[0],
                            K.data(),
                            values[2],
                            u,
                            jacobians != nullptr ? jacobians[0] : nullptr,
                            dintr,
                            jacobians != nullptr ? jacobians[2] : nullptr)) {
    return false;
  }
  residual[0] = u[0] - observed_.x();
  residual[1] = u[1] - observed_.y();
  if (dintr != nullptr) {
    // Chain rule through Expand: f moves fx by 1 and fy by fy0 / fx0; k1 is
    // intrinsic 4 of the full 2x9 block.
    const double ratio = base_[1] / base_[0];
    const int d = radial_ ? 2 : 1;
    for (int r = 0; r < 2; ++r) {
      jacobians[1][r * d] = J_intr[r * 9 + 0] + ratio * J_intr[r * 9 + 1];
      if (radial_) jacobians[1][r * d + 1] = J_intr[r * 9 + 4];
    }
  }
  return true;
}

void ReducedIntrinsicsReprojectionFactor::Expand(const double* refined,
                                                 const PinholeIntrinsics& base,
                                                 bool radial,
                                                 PinholeIntrinsics* K) {
  *K = base;
  (*K)[0] = refined[0];
  (*K)[1] = refined[0] * base[1] / base[0];
  if (radial) (*K)[4] = refined[1];
}

}  // namespace rise
