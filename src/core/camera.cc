// SPDX-License-Identifier: BSD-3-Clause
#include "rise/core/camera.h"

#include <cmath>

#include "rise/core/so3.h"

namespace rise {

bool ProjectBal(const double* camera,
                const double* point,
                double* pixel,
                double* dpixel_dcamera,
                double* dpixel_dpoint) {
  const Eigen::Map<const Eigen::Vector3d> w(camera);
  const Eigen::Map<const Eigen::Vector3d> t(camera + 3);
  const double f = camera[6], k1 = camera[7], k2 = camera[8];
  const Eigen::Map<const Eigen::Vector3d> X(point);

  const Eigen::Matrix3d R = AngleAxisToRotationMatrix(w);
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

}  // namespace rise
