// SPDX-License-Identifier: BSD-3-Clause
// ReducedIntrinsicsReprojectionFactor: analytic Jacobians (pose, refined
// intrinsics, point) against central differences through Problem::Plus in
// both modes (f alone; f and k1) on seeded random cameras whose base
// intrinsics are distorted, plus named edge cases; Expand's fx, fy and k1;
// the residual is PinholeReprojectionFactor's under the expanded intrinsics;
// points behind the camera are undefined.
#include "rise/model/reduced_intrinsics_factor.h"

#include <memory>
#include <random>
#include <vector>

#include <Eigen/Core>
#include <gtest/gtest.h>

#include "rise/core/se3.h"
#include "rise/core/so3.h"
#include "rise/model/pinhole_reprojection_factor.h"
#include "rise/model/problem.h"
#include "rise/model/robust_kernel.h"

#include "testing/numeric_jacobian.h"

namespace rise {
namespace {

double Uniform(std::mt19937* rng, double lo, double hi) { return std::uniform_real_distribution<double>(lo, hi)(*rng); }

Eigen::Vector3d RandomVector(std::mt19937* rng, double scale) {
  return Eigen::Vector3d(Uniform(rng, -scale, scale), Uniform(rng, -scale, scale), Uniform(rng, -scale, scale));
}

// A calibrated lens: every distortion coefficient nonzero (a sign-random
// magnitude), so the fixed ones visibly take part in the projection, and
// fy != fx, so the aspect Expand keeps is not 1.
PinholeIntrinsics RandomBase(std::mt19937* rng) {
  auto signed_magnitude = [rng](double lo, double hi) {
    return (Uniform(rng, 0.0, 1.0) < 0.5 ? -1.0 : 1.0) * Uniform(rng, lo, hi);
  };
  PinholeIntrinsics k;
  k << Uniform(rng, 300, 900), Uniform(rng, 300, 900), Uniform(rng, 250, 400), Uniform(rng, 200, 300),
      signed_magnitude(0.02, 0.3), signed_magnitude(0.01, 0.1), signed_magnitude(0.001, 0.01),
      signed_magnitude(0.001, 0.01), signed_magnitude(0.005, 0.05);
  return k;
}

// A world point in front of camera `pose`, at camera coordinates (x z, y z, z).
Eigen::Vector3d PointInFront(const Vector6d& pose, double x, double y, double z) {
  const Eigen::Vector3d P(x * z, y * z, z);
  return AngleAxisToRotationMatrix(pose.head<3>()).transpose() * (P - pose.tail<3>());
}

Vector6d RandomPose(std::mt19937* rng, double angle) {
  Vector6d pose;
  pose << RandomVector(rng, 1.0).normalized() * angle, RandomVector(rng, 3.0);
  return pose;
}

// The refined block of a mode: f, or (f, k1), both away from the base's.
std::vector<double> RandomRefined(std::mt19937* rng, bool radial) {
  std::vector<double> refined{Uniform(rng, 300, 900)};
  if (radial) refined.push_back(Uniform(rng, -0.3, 0.1));
  return refined;
}

// Adds (pose, refined, point) and a factor observing `observed`; returns the factor id.
int AddScene(Problem* problem,
             const Vector6d& pose,
             const std::vector<double>& refined,
             const PinholeIntrinsics& base,
             bool radial,
             const Eigen::Vector3d& X,
             const Eigen::Vector2d& observed,
             const RobustKernel& kernel = RobustKernel()) {
  const int p = problem->AddVariable(Manifold::kSe3, VariableRole::kPose, pose.data(), 6);
  const int c = problem->AddVariable(
      Manifold::kEuclidean, VariableRole::kCamera, refined.data(), static_cast<int>(refined.size()));
  const int x = problem->AddVariable(Manifold::kEuclidean, VariableRole::kPoint, X.data(), 3);
  return problem->AddFactor(std::make_unique<ReducedIntrinsicsReprojectionFactor>(p, c, x, base, radial, observed),
                            kernel);
}

TEST(ReducedIntrinsicsReprojectionFactorTest, DescribesItsVariables) {
  const ReducedIntrinsicsReprojectionFactor factor(
      2, 0, 7, PinholeIntrinsics::Constant(1.0), true, Eigen::Vector2d(1.5, 2.5));
  EXPECT_EQ(factor.residual_dim(), 2);
  EXPECT_EQ(factor.variables(), (std::vector<int>{2, 0, 7}));
}

TEST(ReducedIntrinsicsReprojectionFactorTest, AnalyticJacobiansMatchCentralDifferencesInBothModes) {
  for (const bool radial : {false, true}) {
    std::mt19937 rng(radial ? 13 : 17);
    for (int trial = 0; trial < 100; ++trial) {
      Problem problem;
      const Vector6d pose = RandomPose(&rng, Uniform(&rng, 0.0, 3.0));
      const PinholeIntrinsics base = RandomBase(&rng);
      const std::vector<double> refined = RandomRefined(&rng, radial);
      const Eigen::Vector3d X =
          PointInFront(pose, Uniform(&rng, -0.6, 0.6), Uniform(&rng, -0.5, 0.5), Uniform(&rng, 1, 20));
      // Every other trial under rise sfm's kernel (pseudo-Huber, 1 px, per
      // block), so the robustified rows are checked too.
      const RobustKernel kernel =
          trial % 2 == 0 ? RobustKernel() : RobustKernel{LossType::kPseudoHuber, 1.0, KernelMode::kPerBlock};
      const int f = AddScene(&problem, pose, refined, base, radial, X, Eigen::Vector2d(320, 240), kernel);
      ASSERT_JACOBIANS_NEAR(problem, f, 1e-6, 1e-6) << (radial ? "radial" : "focal") << " trial " << trial;
    }
  }
}

TEST(ReducedIntrinsicsReprojectionFactorTest, JacobiansAtEdgeCases) {
  PinholeIntrinsics strong;
  strong << 500, 480, 320, 240, -0.45, 0.25, 0.02, -0.015, -0.08;
  struct Case {
    const char* name;
    double angle, x, y, z;
    bool strong_distortion;
  };
  const Case cases[] = {
      {"tiny rotation", 1e-9, 0.3, -0.2, 5.0, false},
      {"zero rotation", 0.0, -0.4, 0.1, 3.0, false},
      {"on the optical axis", 0.7, 0.0, 0.0, 4.0, false},
      {"near the camera", 1.2, 0.2, 0.3, 0.05, false},
      {"strong distortion at the corner", 2.0, 0.6, 0.45, 6.0, true},
  };
  for (const bool radial : {false, true}) {
    std::mt19937 rng(3);
    for (const Case& c : cases) {
      Problem problem;
      const Vector6d pose = RandomPose(&rng, c.angle);
      const PinholeIntrinsics base = c.strong_distortion ? strong : RandomBase(&rng);
      const std::vector<double> refined = RandomRefined(&rng, radial);
      const int f =
          AddScene(&problem, pose, refined, base, radial, PointInFront(pose, c.x, c.y, c.z), Eigen::Vector2d(100, 50));
      ASSERT_JACOBIANS_NEAR(problem, f, 1e-6, 1e-6) << (radial ? "radial: " : "focal: ") << c.name;
    }
  }
}

TEST(ReducedIntrinsicsReprojectionFactorTest, ExpandSetsFocalKeepsTheAspectAndSetsK1OnlyInRadialMode) {
  std::mt19937 rng(29);
  const PinholeIntrinsics base = RandomBase(&rng);
  const double refined[2] = {612.5, -0.125};
  PinholeIntrinsics K;
  ReducedIntrinsicsReprojectionFactor::Expand(refined, base, /*radial=*/true, &K);
  EXPECT_EQ(K[0], refined[0]);
  EXPECT_EQ(K[1], refined[0] * base[1] / base[0]);
  EXPECT_EQ(K[4], refined[1]);
  for (int i : {2, 3, 5, 6, 7, 8}) EXPECT_EQ(K[i], base[i]) << "intrinsic " << i;

  // Focal mode reads refined[0] only and keeps the base's k1.
  ReducedIntrinsicsReprojectionFactor::Expand(refined, base, /*radial=*/false, &K);
  EXPECT_EQ(K[0], refined[0]);
  EXPECT_EQ(K[1], refined[0] * base[1] / base[0]);
  for (int i : {2, 3, 4, 5, 6, 7, 8}) EXPECT_EQ(K[i], base[i]) << "intrinsic " << i;
}

// The same pixel, and the same pose and point Jacobians, as the full factor
// under the expanded intrinsics: the reduced block changes only which
// intrinsics move.
TEST(ReducedIntrinsicsReprojectionFactorTest, IsTheFullFactorUnderTheExpandedIntrinsics) {
  std::mt19937 rng(31);
  for (const bool radial : {false, true}) {
    const Vector6d pose = RandomPose(&rng, 0.8);
    const PinholeIntrinsics base = RandomBase(&rng);
    const std::vector<double> refined = RandomRefined(&rng, radial);
    const Eigen::Vector3d X = PointInFront(pose, 0.2, -0.1, 5.0);
    const Eigen::Vector2d observed(300.0, 200.0);
    PinholeIntrinsics K;
    ReducedIntrinsicsReprojectionFactor::Expand(refined.data(), base, radial, &K);

    const ReducedIntrinsicsReprojectionFactor reduced(0, 1, 2, base, radial, observed);
    const PinholeReprojectionFactor full(0, 1, 2, observed);
    Eigen::Vector2d r_reduced, r_full;
    Eigen::Matrix<double, 2, 6, Eigen::RowMajor> dpose_reduced, dpose_full;
    Eigen::Matrix<double, 2, 3, Eigen::RowMajor> dX_reduced, dX_full;
    double* j_reduced[3] = {dpose_reduced.data(), nullptr, dX_reduced.data()};  // The refined block is optional.
    double* j_full[3] = {dpose_full.data(), nullptr, dX_full.data()};
    const double* v_reduced[3] = {pose.data(), refined.data(), X.data()};
    const double* v_full[3] = {pose.data(), K.data(), X.data()};
    ASSERT_TRUE(reduced.Evaluate(v_reduced, r_reduced.data(), j_reduced));
    ASSERT_TRUE(full.Evaluate(v_full, r_full.data(), j_full));
    EXPECT_LT((r_reduced - r_full).norm(), 1e-12) << (radial ? "radial" : "focal");
    EXPECT_LT((dpose_reduced - dpose_full).norm(), 1e-9) << (radial ? "radial" : "focal");
    EXPECT_LT((dX_reduced - dX_full).norm(), 1e-9) << (radial ? "radial" : "focal");
  }
}

TEST(ReducedIntrinsicsReprojectionFactorTest, PointsOnOrBehindTheCameraAreUndefined) {
  const Vector6d pose = Vector6d::Zero();
  std::mt19937 rng(37);
  const PinholeIntrinsics base = RandomBase(&rng);
  for (const bool radial : {false, true}) {
    const double refined[2] = {500.0, -0.1};
    const ReducedIntrinsicsReprojectionFactor factor(0, 1, 2, base, radial, Eigen::Vector2d(0, 0));
    for (const double z : {-2.0, -1e-12, 0.0}) {
      const Eigen::Vector3d X(0.1, 0.2, z);
      const double* values[3] = {pose.data(), refined, X.data()};
      Eigen::Vector2d r;
      EXPECT_FALSE(factor.Evaluate(values, r.data(), nullptr)) << "z = " << z;
      double dpose[12], drefined[4], dX[6];
      double* jacobians[3] = {dpose, drefined, dX};
      EXPECT_FALSE(factor.Evaluate(values, r.data(), jacobians)) << "z = " << z << ", with Jacobians";
    }
  }
}

}  // namespace
}  // namespace rise
