// SPDX-License-Identifier: BSD-3-Clause
#include "rise/core/so3.h"

#include <cmath>

namespace rise {

Eigen::Matrix3d Hat(const Eigen::Vector3d& w) {
  Eigen::Matrix3d W;
  W << 0.0, -w.z(), w.y(), w.z(), 0.0, -w.x(), -w.y(), w.x(), 0.0;
  return W;
}

Eigen::Matrix3d AngleAxisToRotationMatrix(const Eigen::Vector3d& w) {
  const double theta2 = w.squaredNorm();
  const Eigen::Matrix3d W = Hat(w);
  double a, b;  // R = I + a W + b W^2.
  if (theta2 < 1e-8) {
    // Taylor terms to theta^4: the truncation error is below 1e-17 here.
    a = 1.0 - theta2 / 6.0 + theta2 * theta2 / 120.0;
    b = 0.5 - theta2 / 24.0 + theta2 * theta2 / 720.0;
  } else {
    const double theta = std::sqrt(theta2);
    a = std::sin(theta) / theta;
    b = (1.0 - std::cos(theta)) / theta2;
  }
  return Eigen::Matrix3d::Identity() + a * W + b * W * W;
}

Eigen::Quaterniond AngleAxisToQuaternion(const Eigen::Vector3d& w) {
  const double theta2 = w.squaredNorm();
  double c, s;  // q = (cos(theta/2), s * w) with s = sin(theta/2) / theta.
  if (theta2 < 1e-8) {
    c = 1.0 - theta2 / 8.0 + theta2 * theta2 / 384.0;
    s = 0.5 - theta2 / 48.0 + theta2 * theta2 / 3840.0;
  } else {
    const double theta = std::sqrt(theta2);
    c = std::cos(0.5 * theta);
    s = std::sin(0.5 * theta) / theta;
  }
  return Eigen::Quaterniond(c, s * w.x(), s * w.y(), s * w.z());
}

Eigen::Vector3d QuaternionToAngleAxis(const Eigen::Quaterniond& q_in) {
  Eigen::Quaterniond q = q_in.normalized();
  if (q.w() < 0.0) q.coeffs() = -q.coeffs();  // |angle| <= pi.
  const Eigen::Vector3d v = q.vec();
  const double sin_half = v.norm();
  // atan2 is accurate for both small and near-pi angles, unlike acos(w).
  const double theta = 2.0 * std::atan2(sin_half, q.w());
  if (sin_half < 1e-12) {
    // theta ~ 2 sin_half / w; the relative error of this ratio is O(theta^2).
    return (2.0 / q.w()) * v;
  }
  return (theta / sin_half) * v;
}

Eigen::Vector3d RotationMatrixToAngleAxis(const Eigen::Matrix3d& R) {
  return QuaternionToAngleAxis(Eigen::Quaterniond(R));
}

Eigen::Vector3d LeftPlus(const Eigen::Vector3d& w, const Eigen::Vector3d& dw) {
  return QuaternionToAngleAxis(AngleAxisToQuaternion(dw) * AngleAxisToQuaternion(w));
}

Eigen::Matrix3d LeftJacobian(const Eigen::Vector3d& w) {
  const double theta2 = w.squaredNorm();
  const Eigen::Matrix3d W = Hat(w);
  double a, b;  // J_l = I + a W + b W^2.
  if (theta2 < 1e-8) {
    a = 0.5 - theta2 / 24.0;
    b = 1.0 / 6.0 - theta2 / 120.0;
  } else {
    const double theta = std::sqrt(theta2);
    // 2 sin^2(theta/2) instead of 1 - cos(theta): no cancellation near 0.
    const double s = std::sin(0.5 * theta);
    a = 2.0 * s * s / theta2;
    b = (theta - std::sin(theta)) / (theta2 * theta);
  }
  return Eigen::Matrix3d::Identity() + a * W + b * W * W;
}

Eigen::Matrix3d LeftJacobianInverse(const Eigen::Vector3d& w) {
  const double theta2 = w.squaredNorm();
  const Eigen::Matrix3d W = Hat(w);
  double b;  // J_l^-1 = I - W/2 + b W^2, b = (1 - (theta/2) cot(theta/2)) / theta^2.
  if (theta2 < 1e-4) {
    // The closed form cancels to ~eps/theta^2 here; the series' next term
    // (theta^6 / 1209600) is below 1e-18 for theta < 1e-2.
    b = 1.0 / 12.0 + theta2 / 720.0 + theta2 * theta2 / 30240.0;
  } else {
    const double theta = std::sqrt(theta2);
    const double half = 0.5 * theta;
    b = (1.0 - half / std::tan(half)) / theta2;
  }
  return Eigen::Matrix3d::Identity() - 0.5 * W + b * W * W;
}

}  // namespace rise
