// SPDX-License-Identifier: BSD-3-Clause
#include "rise/core/camera.h"

#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>

#include "rise/core/so3.h"

namespace rise {
namespace {

// R(w) through a small per-thread table keyed by w's bits. A BAL problem has
// thousands of observations per camera, evaluated in point order, so the
// same few hundred rotations are converted again and again; R is a pure
// function of w, so a hit returns exactly what the conversion would and
// results do not depend on what was evaluated before.
Eigen::Matrix3d RotationOfCamera(const double* w) {
  struct Entry {
    // An all-ones NaN key maps to NaN, what the conversion gives for it.
    std::uint64_t key[3] = {~0ull, ~0ull, ~0ull};
    Eigen::Matrix3d R = Eigen::Matrix3d::Constant(std::numeric_limits<double>::quiet_NaN());
  };
  constexpr std::size_t kSlots = 256;
  thread_local std::array<Entry, kSlots> table;
  std::uint64_t key[3];
  std::memcpy(key, w, sizeof(key));
  const std::uint64_t mix = (key[0] * 0x9E3779B97F4A7C15ull) ^ (key[1] * 0xC2B2AE3D27D4EB4Full) ^
                            (key[2] * 0x165667B19E3779F9ull);
  Entry& e = table[(mix >> 32) & (kSlots - 1)];
  if (e.key[0] != key[0] || e.key[1] != key[1] || e.key[2] != key[2]) {
    e.R = AngleAxisToRotationMatrix(Eigen::Map<const Eigen::Vector3d>(w));
    std::memcpy(e.key, key, sizeof(key));
  }
  return e.R;
}

}  // namespace

bool ProjectBal(const double* camera,
                const double* point,
                double* pixel,
                double* dpixel_dcamera,
                double* dpixel_dpoint) {
  const Eigen::Map<const Eigen::Vector3d> t(camera + 3);
  const double f = camera[6], k1 = camera[7], k2 = camera[8];
  const Eigen::Map<const Eigen::Vector3d> X(point);

  const Eigen::Matrix3d R = RotationOfCamera(camera);
  const Eigen::Vector3d RX = R * X;
  const Eigen::Vector3d P = RX + t;
  if (!(std::abs(P.z()) > 1e-300)) return false;
  const double inv_z = 1.0 / P.z();
  const Eigen::Vector2d p(-P.x() * inv_z, -P.y() * inv_z);
  const double r2 = p.squaredNorm();
  const double dist = 1.0 + r2 * (k1 + k2 * r2);
  pixel[0] = f * dist * p.x();
  pixel[1] = f * dist * p.y();
  if (dpixel_dcamera == nullptr && dpixel_dpoint == nullptr) return true;

  // du/dp = f (dist I + 2 (k1 + 2 k2 r2) p p^T); dp/dP = [-1/z 0 x/z^2; 0 -1/z y/z^2].
  const Eigen::Matrix2d du_dp =
      f * (dist * Eigen::Matrix2d::Identity() + 2.0 * (k1 + 2.0 * k2 * r2) * p * p.transpose());
  Eigen::Matrix<double, 2, 3> dp_dP;
  dp_dP << -inv_z, 0.0, -p.x() * inv_z, 0.0, -inv_z, -p.y() * inv_z;
  const Eigen::Matrix<double, 2, 3> du_dP = du_dp * dp_dP;

  if (dpixel_dcamera != nullptr) {
    Eigen::Map<Eigen::Matrix<double, 2, 9, Eigen::RowMajor>> J(dpixel_dcamera);
    J.block<2, 3>(0, 0) = -du_dP * Hat(RX);  // dP/d(dw) = -[R X]x (left perturbation).
    J.block<2, 3>(0, 3) = du_dP;             // dP/dt = I.
    J.col(6) = dist * p;
    J.col(7) = (f * r2) * p;
    J.col(8) = (f * r2 * r2) * p;
  }
  if (dpixel_dpoint != nullptr) {
    Eigen::Map<Eigen::Matrix<double, 2, 3, Eigen::RowMajor>> J(dpixel_dpoint);
    J = du_dP * R;
  }
  return true;
}

Eigen::Vector3d BalCameraCenter(const double* camera) {
  const Eigen::Matrix3d R = AngleAxisToRotationMatrix(Eigen::Map<const Eigen::Vector3d>(camera));
  return -R.transpose() * Eigen::Map<const Eigen::Vector3d>(camera + 3);
}

namespace {

bool AllFinite(const double* x, int n) {
  for (int i = 0; i < n; ++i) {
    if (!std::isfinite(x[i])) return false;
  }
  return true;
}

}  // namespace

bool ProjectPinholeRadTan(const double* cam_from_world,
                          const double* intrinsics,
                          const double* point,
                          double* pixel,
                          double* dpixel_dpose,
                          double* dpixel_dintrinsics,
                          double* dpixel_dpoint) {
  if (!AllFinite(cam_from_world, 6) || !AllFinite(intrinsics, kPinholeIntrinsicsDim) || !AllFinite(point, 3)) {
    return false;
  }
  const Eigen::Matrix3d R = AngleAxisToRotationMatrix(Eigen::Map<const Eigen::Vector3d>(cam_from_world));
  const Eigen::Vector3d P = R * Eigen::Map<const Eigen::Vector3d>(point) + Eigen::Map<const Eigen::Vector3d>(cam_from_world + 3);
  if (!(P.z() > 0.0)) return false;
  const double fx = intrinsics[0], fy = intrinsics[1], cx = intrinsics[2], cy = intrinsics[3];
  const double k1 = intrinsics[4], k2 = intrinsics[5], p1 = intrinsics[6], p2 = intrinsics[7], k3 = intrinsics[8];

  const double inv_z = 1.0 / P.z();
  const double x = P.x() * inv_z, y = P.y() * inv_z;
  const double xx = x * x, yy = y * y, xy = x * y;
  const double r2 = xx + yy;
  const double a = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
  const double xd = a * x + 2.0 * p1 * xy + p2 * (r2 + 2.0 * xx);
  const double yd = a * y + p1 * (r2 + 2.0 * yy) + 2.0 * p2 * xy;
  const double u = fx * xd + cx, v = fy * yd + cy;
  if (!std::isfinite(u) || !std::isfinite(v)) return false;
  pixel[0] = u;
  pixel[1] = v;
  if (dpixel_dpose == nullptr && dpixel_dintrinsics == nullptr && dpixel_dpoint == nullptr) return true;

  if (dpixel_dintrinsics != nullptr) {
    Eigen::Map<Eigen::Matrix<double, 2, 9, Eigen::RowMajor>> J(dpixel_dintrinsics);
    const double r4 = r2 * r2;
    J << xd, 0.0, 1.0, 0.0, fx * x * r2, fx * x * r4, fx * 2.0 * xy, fx * (r2 + 2.0 * xx), fx * x * r4 * r2,  //
        0.0, yd, 0.0, 1.0, fy * y * r2, fy * y * r4, fy * (r2 + 2.0 * yy), fy * 2.0 * xy, fy * y * r4 * r2;
  }
  if (dpixel_dpose == nullptr && dpixel_dpoint == nullptr) return true;

  // d(x', y')/d(x, y), with da/dr2 = k1 + 2 k2 r2 + 3 k3 r2^2 and dr2/dx = 2 x.
  const double da = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2);
  Eigen::Matrix2d dd_dn;
  dd_dn << a + 2.0 * xx * da + 2.0 * p1 * y + 6.0 * p2 * x, 2.0 * xy * da + 2.0 * p1 * x + 2.0 * p2 * y,
      2.0 * xy * da + 2.0 * p1 * x + 2.0 * p2 * y, a + 2.0 * yy * da + 6.0 * p1 * y + 2.0 * p2 * x;
  Eigen::Matrix<double, 2, 3> dn_dP;
  dn_dP << inv_z, 0.0, -x * inv_z, 0.0, inv_z, -y * inv_z;
  const Eigen::Matrix<double, 2, 3> du_dP = Eigen::DiagonalMatrix<double, 2>(fx, fy) * dd_dn * dn_dP;

  if (dpixel_dpose != nullptr) {
    Eigen::Map<Eigen::Matrix<double, 2, 6, Eigen::RowMajor>> J(dpixel_dpose);
    J.block<2, 3>(0, 0) = -du_dP * Hat(P);  // dP/d(dw) = -[P]x: the left perturbation rotates P itself.
    J.block<2, 3>(0, 3) = du_dP;
  }
  if (dpixel_dpoint != nullptr) {
    Eigen::Map<Eigen::Matrix<double, 2, 3, Eigen::RowMajor>> J(dpixel_dpoint);
    J = du_dP * R;
  }
  return true;
}

}  // namespace rise
