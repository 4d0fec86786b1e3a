// SPDX-License-Identifier: BSD-3-Clause
// BalReprojectionFactor: residual (u - observed) / sigma and its Jacobians
// against ProjectBal, sigma scaling, optional Jacobian blocks, the undefined
// case, and the numeric check through the Problem on seeded random scenes.
#include "rise/model/bal_reprojection_factor.h"

#include <cmath>
#include <memory>
#include <random>
#include <vector>

#include <Eigen/Core>
#include <gtest/gtest.h>

#include "rise/core/camera.h"
#include "rise/core/so3.h"
#include "rise/model/problem.h"

#include "testing/numeric_jacobian.h"

namespace rise {
namespace {

using CameraJacobian = Eigen::Matrix<double, 2, 9, Eigen::RowMajor>;
using PointJacobian = Eigen::Matrix<double, 2, 3, Eigen::RowMajor>;

BalCamera TestCamera() {
  BalCamera c;
  c << 0.3, -0.5, 0.8, 0.4, -0.2, -1.5, 750.0, -0.15, 0.03;
  return c;
}

Eigen::Vector3d PointAt(const BalCamera& camera, const Eigen::Vector3d& P) {
  return AngleAxisToRotationMatrix(camera.head<3>()).transpose() * (P - camera.segment<3>(3));
}

struct Evaluation {
  bool ok = false;
  Eigen::Vector2d r;
  CameraJacobian J_cam;
  PointJacobian J_point;
};

Evaluation Evaluate(const BalReprojectionFactor& factor, const BalCamera& camera, const Eigen::Vector3d& X) {
  Evaluation e;
  const double* values[2] = {camera.data(), X.data()};
  double* jacobians[2] = {e.J_cam.data(), e.J_point.data()};
  e.ok = factor.Evaluate(values, e.r.data(), jacobians);
  return e;
}

TEST(BalReprojectionFactorTest, DescribesItsVariablesAndObservation) {
  const BalReprojectionFactor factor(4, 11, Eigen::Vector2d(3.5, -2.0), 2.0);
  EXPECT_EQ(factor.residual_dim(), 2);
  EXPECT_EQ(factor.variables(), (std::vector<int>{4, 11}));
  EXPECT_EQ(factor.observed(), Eigen::Vector2d(3.5, -2.0));
}

TEST(BalReprojectionFactorTest, ResidualAndJacobiansAreTheProjectionsOverSigma) {
  const BalCamera camera = TestCamera();
  const Eigen::Vector3d X = PointAt(camera, Eigen::Vector3d(0.6, -0.3, -4.0));
  Eigen::Vector2d u;
  CameraJacobian du_dcam;
  PointJacobian du_dpoint;
  ASSERT_TRUE(ProjectBal(camera.data(), X.data(), u.data(), du_dcam.data(), du_dpoint.data()));
  const Eigen::Vector2d observed = u + Eigen::Vector2d(3.0, -7.5);
  for (double sigma : {1.0, 0.5, 2.5, 1e-3, 40.0}) {
    const BalReprojectionFactor factor(0, 1, observed, sigma);
    const Evaluation e = Evaluate(factor, camera, X);
    ASSERT_TRUE(e.ok);
    // Multiplication by 1/sigma instead of division: within an ulp or two.
    const double tol = 4e-16;
    EXPECT_TRUE(testing::MatricesNear(e.r, (u - observed) / sigma, tol, 0.0, "residual")) << "sigma " << sigma;
    EXPECT_TRUE(testing::MatricesNear(e.J_cam, du_dcam / sigma, tol, 0.0, "dres_dcam")) << "sigma " << sigma;
    EXPECT_TRUE(testing::MatricesNear(e.J_point, du_dpoint / sigma, tol, 0.0, "dres_dpoint")) << "sigma " << sigma;
  }
  // The default sigma is 1 pixel, bit for bit.
  const Evaluation unit = Evaluate(BalReprojectionFactor(0, 1, observed), camera, X);
  EXPECT_EQ(unit.r, u - observed);
  EXPECT_EQ(unit.J_cam, du_dcam);
  EXPECT_EQ(unit.J_point, du_dpoint);
}

TEST(BalReprojectionFactorTest, SigmaScalesResidualAndJacobianTogether) {
  const BalCamera camera = TestCamera();
  const Eigen::Vector3d X = PointAt(camera, Eigen::Vector3d(-0.2, 0.9, -2.5));
  const Eigen::Vector2d observed(10.0, -20.0);
  const Evaluation one = Evaluate(BalReprojectionFactor(0, 1, observed, 1.0), camera, X);
  for (double sigma : {0.25, 2.0, 3.0}) {
    const Evaluation scaled = Evaluate(BalReprojectionFactor(0, 1, observed, sigma), camera, X);
    EXPECT_TRUE(testing::MatricesNear(sigma * scaled.r, one.r, 4e-16, 0.0, "sigma * r"));
    EXPECT_TRUE(testing::MatricesNear(sigma * scaled.J_cam, one.J_cam, 4e-16, 0.0, "sigma * J_cam"));
    EXPECT_TRUE(testing::MatricesNear(sigma * scaled.J_point, one.J_point, 4e-16, 0.0, "sigma * J_point"));
    // Whitened cost |r|^2 scales by 1 / sigma^2.
    EXPECT_NEAR(scaled.r.squaredNorm(), one.r.squaredNorm() / (sigma * sigma), 1e-14 * one.r.squaredNorm());
  }
}

TEST(BalReprojectionFactorTest, JacobianBlocksAreOptional) {
  const BalCamera camera = TestCamera();
  const Eigen::Vector3d X = PointAt(camera, Eigen::Vector3d(0.1, 0.2, -3.0));
  const BalReprojectionFactor factor(0, 1, Eigen::Vector2d(1.0, 2.0), 1.5);
  const Evaluation both = Evaluate(factor, camera, X);
  ASSERT_TRUE(both.ok);
  const double* values[2] = {camera.data(), X.data()};
  Eigen::Vector2d r;
  ASSERT_TRUE(factor.Evaluate(values, r.data(), nullptr));
  EXPECT_EQ(r, both.r);
  CameraJacobian J_cam;
  double* cam_only[2] = {J_cam.data(), nullptr};
  ASSERT_TRUE(factor.Evaluate(values, r.data(), cam_only));
  EXPECT_EQ(r, both.r);
  EXPECT_EQ(J_cam, both.J_cam);
  PointJacobian J_point;
  double* point_only[2] = {nullptr, J_point.data()};
  ASSERT_TRUE(factor.Evaluate(values, r.data(), point_only));
  EXPECT_EQ(r, both.r);
  EXPECT_EQ(J_point, both.J_point);
}

TEST(BalReprojectionFactorTest, PointOnTheCameraPlaneIsUndefined) {
  BalCamera camera;
  camera << 0, 0, 0, 0.5, -1.0, 5.0, 800.0, 0.0, 0.0;  // R = I: P.z = X.z + 5 exactly.
  const Eigen::Vector3d X(1.0, 2.0, -5.0);
  EXPECT_FALSE(Evaluate(BalReprojectionFactor(0, 1, Eigen::Vector2d(0, 0), 2.0), camera, X).ok);
}

TEST(BalReprojectionFactorTest, PointBehindTheCameraKeepsTheBalResidual) {
  const BalCamera camera = TestCamera();
  const Eigen::Vector3d X = PointAt(camera, Eigen::Vector3d(0.4, 0.2, 3.0));  // P.z > 0.
  Eigen::Vector2d u;
  ASSERT_TRUE(ProjectBal(camera.data(), X.data(), u.data(), nullptr, nullptr));
  const Eigen::Vector2d observed(5.0, 5.0);
  const Evaluation e = Evaluate(BalReprojectionFactor(0, 1, observed), camera, X);
  ASSERT_TRUE(e.ok);
  EXPECT_EQ(e.r, u - observed);  // Not zeroed.
  EXPECT_NE(e.r, Eigen::Vector2d::Zero());
}

TEST(BalReprojectionFactorTest, NumericCheckOnRandomScenes) {
  std::mt19937 rng(7);
  std::normal_distribution<double> normal(0.0, 1.0);
  std::uniform_real_distribution<double> angle(0.0, 3.1), image(-0.5, 0.5), depth(2.0, 15.0), sigma(0.5, 3.0);
  const LossType types[] = {LossType::kNone, LossType::kHuber, LossType::kPseudoHuber, LossType::kCauchy};
  for (int i = 0; i < 100; ++i) {
    BalCamera camera;
    camera << angle(rng) * Eigen::Vector3d(normal(rng), normal(rng), normal(rng)).normalized(), normal(rng),
        normal(rng), normal(rng), 400.0 + 600.0 * std::abs(normal(rng)), 0.1 * normal(rng), 0.01 * normal(rng);
    // Mostly in front; every tenth point behind the camera (BAL projects it too).
    const double z = (i % 10 == 9 ? 1.0 : -1.0) * depth(rng);
    const Eigen::Vector3d X = PointAt(camera, Eigen::Vector3d(-z * image(rng), -z * image(rng), z));
    Eigen::Vector2d u;
    ASSERT_TRUE(ProjectBal(camera.data(), X.data(), u.data(), nullptr, nullptr));
    Problem problem;
    const int c = problem.AddVariable(Manifold::kBalCamera, VariableRole::kCamera, camera.data(), kBalCameraDim);
    const int p = problem.AddVariable(Manifold::kEuclidean, VariableRole::kPoint, X.data(), kPointDim);
    RobustKernel kernel;
    kernel.type = types[i % 4];
    kernel.scale = 1.0 + (i % 3);
    kernel.mode = i % 2 == 0 ? KernelMode::kPerBlock : KernelMode::kPerComponent;
    const Eigen::Vector2d noise(3.0 * normal(rng), 3.0 * normal(rng));
    problem.AddFactor(std::make_unique<BalReprojectionFactor>(c, p, u + noise, sigma(rng)), kernel);
    EXPECT_JACOBIANS_NEAR(problem, 0, 1e-6, 1e-6) << "case " << i;
  }
}

}  // namespace
}  // namespace rise
