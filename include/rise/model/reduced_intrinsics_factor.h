// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_MODEL_REDUCED_INTRINSICS_FACTOR_H_
#define RISE_MODEL_REDUCED_INTRINSICS_FACTOR_H_

#include <Eigen/Core>

#include "rise/model/factor.h"
#include "rise/model/pinhole_reprojection_factor.h"

namespace rise {

// PinholeReprojectionFactor (raw pixels, sigma 1) for a camera of which only
// f, or f and k1 (COLMAP's SIMPLE_RADIAL), are estimated: the other
// intrinsics stay exactly at the base ones, where priors would need extreme
// weights. Variables (pose, refined, point): the pose a Manifold::kSe3
// world-to-camera block, `refined` a Euclidean (f) or (f, k1), the point a
// Euclidean 3-vector. Evaluate returns false for points behind the camera.
class ReducedIntrinsicsReprojectionFactor final : public Factor {
 public:
  // `base` gives the fixed intrinsics and fy / fx (kept as f moves); `radial`
  // selects (f, k1) over f alone.
  ReducedIntrinsicsReprojectionFactor(
      int pose, int refined, int point, const PinholeIntrinsics& base, bool radial, const Eigen::Vector2d& observed);
  bool Evaluate(const double* const* values, double* residual, double* const* jacobians) const override;

  // The full 9 intrinsics the refined block stands for: base with fx = f,
  // fy = f * fy0 / fx0 and, if `radial`, k1 = refined[1]. Callers that show
  // or export the camera use it, so they see what the factor projects with.
  static void Expand(const double* refined, const PinholeIntrinsics& base, bool radial, PinholeIntrinsics* K);

 private:
  PinholeIntrinsics base_;
  bool radial_;
  Eigen::Vector2d observed_;
};

}  // namespace rise

#endif  // RISE_MODEL_REDUCED_INTRINSICS_FACTOR_H_
