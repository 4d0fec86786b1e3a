// SPDX-License-Identifier: BSD-3-Clause
// TriangulateLinear recovers a point exactly from exact rays, under both
// camera conventions that use it (OpenCV's +z, BAL's -z), and refuses rays
// that do not determine it.
#include "rise/core/triangulation.h"

#include <array>
#include <vector>

#include <Eigen/Dense>
#include <gtest/gtest.h>

#include "rise/core/so3.h"

namespace rise {
namespace {

using Pose = std::array<double, 6>;

Eigen::Vector3d CamFromWorld(const Pose& p, const Eigen::Vector3d& X) {
  return AngleAxisToRotationMatrix(Eigen::Vector3d(p[0], p[1], p[2])) * X + Eigen::Vector3d(p[3], p[4], p[5]);
}

std::vector<Pose> Poses() {
  return {Pose{0.0, 0.0, 0.0, 0.0, 0.0, 0.0}, Pose{0.02, -0.3, 0.01, 1.0, 0.1, 0.0},
          Pose{-0.1, 0.2, 0.05, -0.8, 0.3, 0.4}};
}

TEST(TriangulateLinearTest, RecoversThePointFromExactRays) {
  const Eigen::Vector3d X(0.3, -0.2, 5.0);
  std::vector<const double*> poses;
  std::vector<Eigen::Vector2d> rays;
  const std::vector<Pose> p = Poses();
  for (const Pose& pose : p) {
    const Eigen::Vector3d P = CamFromWorld(pose, X);
    poses.push_back(pose.data());
    rays.push_back(P.head<2>() / P.z());
  }
  Eigen::Vector3d estimate;
  ASSERT_TRUE(TriangulateLinear(poses, rays, &estimate));
  EXPECT_LT((estimate - X).norm(), 1e-9);
}

TEST(TriangulateLinearTest, BalCamerasPassTheNegatedRay) {
  // A BAL camera looks down -z: p = -P.xy / P.z.
  const Eigen::Vector3d X(0.3, -0.2, -5.0);
  std::vector<const double*> poses;
  std::vector<Eigen::Vector2d> rays;
  const std::vector<Pose> p = Poses();
  for (const Pose& pose : p) {
    const Eigen::Vector3d P = CamFromWorld(pose, X);
    ASSERT_LT(P.z(), 0.0);
    const Eigen::Vector2d bal = -P.head<2>() / P.z();
    poses.push_back(pose.data());
    rays.push_back(-bal);
  }
  Eigen::Vector3d estimate;
  ASSERT_TRUE(TriangulateLinear(poses, rays, &estimate));
  EXPECT_LT((estimate - X).norm(), 1e-9);
}

TEST(TriangulateLinearTest, RefusesRaysThatDoNotDetermineThePoint) {
  const Pose a{0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
  const Pose b{0.0, 0.0, 0.0, 0.0, 0.0, 0.0};  // the same centre: parallel rays.
  Eigen::Vector3d X;
  EXPECT_FALSE(TriangulateLinear({a.data(), b.data()}, {Eigen::Vector2d(0.1, 0.2), Eigen::Vector2d(0.1, 0.2)}, &X));
  EXPECT_FALSE(TriangulateLinear({a.data()}, {Eigen::Vector2d(0.1, 0.2)}, &X));
  const Pose c{0.0, 0.0, 0.0, 1.0, 0.0, 0.0};
  EXPECT_FALSE(TriangulateLinear({a.data(), c.data()}, {Eigen::Vector2d(0.1, 0.2), Eigen::Vector2d(NAN, 0.2)}, &X));
}

}  // namespace
}  // namespace rise
