// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_MODEL_PINHOLE_REPROJECTION_FACTOR_H_
#define RISE_MODEL_PINHOLE_REPROJECTION_FACTOR_H_

#include <Eigen/Core>

#include "rise/model/factor.h"

namespace rise {

// OpenCV's pinhole camera with radial-tangential distortion, exactly as
// cv::projectPoints with distCoeffs (k1, k2, p1, p2, k3): 9 intrinsics
// (fx, fy, cx, cy, k1, k2, p1, p2, k3). With P = R X + t (world to camera,
// z forward), x = P.x / P.z, y = P.y / P.z, r2 = x^2 + y^2,
// a = 1 + k1 r2 + k2 r2^2 + k3 r2^3:
//   x' = a x + 2 p1 x y + p2 (r2 + 2 x^2),  y' = a y + p1 (r2 + 2 y^2) + 2 p2 x y,
//   u = fx x' + cx,  v = fy y' + cy.
// Pixel coordinates are OpenCV's: the centre of the top-left pixel is (0, 0).
constexpr int kPinholeIntrinsicsDim = 9;
using PinholeIntrinsics = Eigen::Matrix<double, kPinholeIntrinsicsDim, 1>;

// Projects world `point` with the camera pose `cam_from_world` (a
// Manifold::kSe3 block (w, t): P = R(w) X + t) and `intrinsics` into `pixel`.
// Non-null Jacobians are filled row-major: w.r.t. the pose's left tangent
// (dw, dt) in rise's SE(3) order (rotation first; (R, t) <- Exp(dw, dt) (R, t)
// moves P by dw x P + dt), the 9 intrinsics in the order above, and the world
// point. Returns false, outputs untouched, when P.z <= 0 (behind the camera,
// where OpenCV's model is not a camera) or an input is not finite.
bool ProjectPinholeRadTan(const double* cam_from_world,
                          const double* intrinsics,
                          const double* point,
                          double* pixel,
                          double* dpixel_dpose /* 2x6, or nullptr */,
                          double* dpixel_dintrinsics /* 2x9, or nullptr */,
                          double* dpixel_dpoint /* 2x3, or nullptr */);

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
