// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_CORE_CAMERA_H_
#define RISE_CORE_CAMERA_H_

#include <Eigen/Core>

namespace rise {

// BAL / Bundler camera: 9 parameters (angle-axis w[3], t[3], f, k1, k2).
// P = R(w) X + t, p = -P.xy / P.z, u = f (1 + k1 |p|^2 + k2 |p|^4) p.
// The camera looks down -z; u is in pixels from the image centre, y up.
constexpr int kBalCameraDim = 9;
constexpr int kPointDim = 3;

using BalCamera = Eigen::Matrix<double, 9, 1>;

// Projects `point` (world) with `camera` into `pixel`. When the Jacobian
// pointers are non-null fills them with respect to the camera's tangent
// (left rotation perturbation dw, then t, f, k1, k2) and the point (world).
// Returns false when the point lies on the camera plane (|P.z| below 1e-300),
// where the projection is undefined; the outputs are then left untouched.
bool ProjectBal(const double* camera,
                const double* point,
                double* pixel,
                double* dpixel_dcamera /* 2x9 row-major, or nullptr */,
                double* dpixel_dpoint /* 2x3 row-major, or nullptr */);

// The camera centre in world coordinates, c = -R^T t.
Eigen::Vector3d BalCameraCenter(const double* camera);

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

}  // namespace rise

#endif  // RISE_CORE_CAMERA_H_
