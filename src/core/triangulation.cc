// SPDX-License-Identifier: BSD-3-Clause
#include "rise/core/triangulation.h"

#include <Eigen/Dense>

#include "rise/core/so3.h"

namespace rise {

bool TriangulateLinear(const std::vector<const double*>& poses, const std::vector<Eigen::Vector2d>& rays,
                       Eigen::Vector3d* X) {
  const int k = static_cast<int>(poses.size());
  if (k < 2 || rays.size() != poses.size()) return false;
  Eigen::MatrixXd A(2 * k, 3);
  Eigen::VectorXd b(2 * k);
  for (int i = 0; i < k; ++i) {
    const Eigen::Matrix3d R = AngleAxisToRotationMatrix(Eigen::Vector3d(poses[i][0], poses[i][1], poses[i][2]));
    const Eigen::Vector3d t(poses[i][3], poses[i][4], poses[i][5]);
    // P.xy = ray P.z, i.e. (R.row(a) - ray_a R.row(2)) X = ray_a t_z - t_a.
    for (int a = 0; a < 2; ++a) {
      A.row(2 * i + a) = R.row(a) - rays[i][a] * R.row(2);
      b[2 * i + a] = rays[i][a] * t[2] - t[a];
    }
  }
  if (!A.allFinite() || !b.allFinite()) return false;
  const Eigen::JacobiSVD<Eigen::MatrixXd> svd(A, Eigen::ComputeThinU | Eigen::ComputeThinV);
  const Eigen::Vector3d sv = svd.singularValues();
  if (!(sv[2] > 1e-9 * sv[0])) return false;
  *X = svd.solve(b);
  return X->allFinite();
}

}  // namespace rise
