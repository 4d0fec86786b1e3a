// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_CORE_TRIANGULATION_H_
#define RISE_CORE_TRIANGULATION_H_

#include <vector>

#include <Eigen/Core>

namespace rise {

// Linear (DLT) triangulation of one point from rays (x, y) = P.xy / P.z
// under cam_from_world poses (w, t) with P = R X + t: two rows per view,
// solved by SVD. False when the rays do not determine X (fewer than two,
// nearly parallel, or not finite). BAL's cameras look down -z: pass -p.
bool TriangulateLinear(const std::vector<const double*>& poses, const std::vector<Eigen::Vector2d>& rays,
                       Eigen::Vector3d* X);

}  // namespace rise

#endif  // RISE_CORE_TRIANGULATION_H_
