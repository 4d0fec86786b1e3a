// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_SRC_SFM_GEOMETRY_H_
#define RISE_SRC_SFM_GEOMETRY_H_

// Pose and ray-angle helpers shared by the scene, the two-view checks and
// registration. Poses are Manifold::kSe3 cam_from_world blocks (w, t):
// X_cam = R(w) X + t.
#include <algorithm>
#include <cmath>
#include <vector>

#include <Eigen/Core>

#include "rise/core/so3.h"

namespace rise::internal {

constexpr double kDegToRad = M_PI / 180.0;

inline Eigen::Matrix3d RotationOf(const double* pose) {
  return AngleAxisToRotationMatrix(Eigen::Vector3d(pose[0], pose[1], pose[2]));
}

// The camera centre in the world: -R^T t.
inline Eigen::Vector3d CentreOf(const double* pose) {
  return -RotationOf(pose).transpose() * Eigen::Vector3d(pose[3], pose[4], pose[5]);
}

// Largest angle, at X, between the rays to the given camera centres.
inline double MaxAngle(const std::vector<Eigen::Vector3d>& centres, const Eigen::Vector3d& X) {
  double best = 0.0;
  for (size_t i = 0; i < centres.size(); ++i) {
    for (size_t j = i + 1; j < centres.size(); ++j) {
      const Eigen::Vector3d a = centres[i] - X, b = centres[j] - X;
      const double c = a.dot(b) / std::max(a.norm() * b.norm(), 1e-300);
      best = std::max(best, std::acos(std::clamp(c, -1.0, 1.0)));
    }
  }
  return best;
}

}  // namespace rise::internal

#endif  // RISE_SRC_SFM_GEOMETRY_H_
