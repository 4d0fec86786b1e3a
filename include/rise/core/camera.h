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

}  // namespace rise

#endif  // RISE_CORE_CAMERA_H_
