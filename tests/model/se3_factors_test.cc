// SPDX-License-Identifier: BSD-3-Clause
// Se3BetweenFactor and Se3PriorFactor: zero residual at the measurement, the
// residual against a direct evaluation of S Log(E), analytic Jacobians against
// central differences through Problem::Plus on many seeded random poses
// (near-zero and large rotations, large residuals), with no kernel and with
// per-component pseudo-Huber, optional Jacobian blocks, and non-finite input.
#include "rise/model/se3_factors.h"

#include <cmath>
#include <limits>
#include <memory>
#include <random>
#include <vector>

#include <Eigen/Core>
#include <gtest/gtest.h>

#include "rise/core/se3.h"
#include "rise/core/so3.h"
#include "rise/model/problem.h"
#include "rise/model/robust_kernel.h"

#include "testing/eigen_helpers.h"
#include "testing/numeric_jacobian.h"

namespace rise {
namespace {

constexpr double kPi = 3.14159265358979323846;

using Jacobian = Eigen::Matrix<double, 6, 6, Eigen::RowMajor>;

using testing::RandomUnit;

Vector6d RandomPose(double angle, double translation, std::mt19937* rng) {
  Vector6d p;
  p << angle * RandomUnit(rng), translation * RandomUnit(rng);
  return p;
}

// A random upper-triangular square-root information with a positive diagonal.
Matrix6d RandomSqrtInformation(std::mt19937* rng) {
  std::uniform_real_distribution<double> diag(0.5, 20.0), off(-2.0, 2.0);
  Matrix6d S = Matrix6d::Zero();
  for (int r = 0; r < 6; ++r) {
    S(r, r) = diag(*rng);
    for (int c = r + 1; c < 6; ++c) S(r, c) = off(*rng);
  }
  return S;
}

TEST(Se3FactorsTest, DescribeTheirVariables) {
  const Se3BetweenFactor between(3, 7, Vector6d::Zero(), Matrix6d::Identity());
  EXPECT_EQ(between.residual_dim(), 6);
  EXPECT_EQ(between.variables(), (std::vector<int>{3, 7}));
  const Se3PriorFactor prior(2, Vector6d::Zero(), Matrix6d::Identity());
  EXPECT_EQ(prior.residual_dim(), 6);
  EXPECT_EQ(prior.variables(), (std::vector<int>{2}));
}

TEST(Se3FactorsTest, ResidualIsZeroAtTheMeasurementAndMatchesTheDefinition) {
  std::mt19937 rng(1);
  for (int trial = 0; trial < 50; ++trial) {
    const Vector6d T_i = RandomPose(3.0 * trial / 50.0, 5.0, &rng);
    const Vector6d T_ij = RandomPose(0.2 + 2.5 * trial / 50.0, 2.0, &rng);
    const Vector6d T_j = Se3Compose(T_i, T_ij);
    const Matrix6d S = RandomSqrtInformation(&rng);
    const Se3BetweenFactor between(0, 1, T_ij, S);
    Vector6d r;
    const double* values[2] = {T_i.data(), T_j.data()};
    ASSERT_TRUE(between.Evaluate(values, r.data(), nullptr));
    EXPECT_LT(r.norm(), 1e-11) << r.transpose();
    const Se3PriorFactor prior(0, T_i, S);
    ASSERT_TRUE(prior.Evaluate(values, r.data(), nullptr));
    EXPECT_LT(r.norm(), 1e-11) << r.transpose();
    // Away from the measurement: r = S Log(T_ij^-1 T_i^-1 T_k).
    const Vector6d T_k = RandomPose(1.0, 3.0, &rng);
    const double* other[2] = {T_i.data(), T_k.data()};
    ASSERT_TRUE(between.Evaluate(other, r.data(), nullptr));
    const Vector6d expected = S * Se3Log(Se3Compose(Se3Inverse(T_ij), Se3Compose(Se3Inverse(T_i), T_k)));
    EXPECT_LT((r - expected).norm(), 1e-12 * (1.0 + expected.norm()));
  }
}

// Adds poses T_i, T_j, a between factor and a prior (on T_j) to a problem and
// checks both against central differences.
void CheckJacobians(const Vector6d& T_i,
                    const Vector6d& T_j,
                    const Vector6d& T_ij,
                    const Vector6d& T_prior,
                    const Matrix6d& S,
                    const RobustKernel& kernel) {
  Problem problem;
  const int i = problem.AddVariable(Manifold::kSe3, VariableRole::kPose, T_i.data(), 6);
  const int j = problem.AddVariable(Manifold::kSe3, VariableRole::kPose, T_j.data(), 6);
  const int between = problem.AddFactor(std::make_unique<Se3BetweenFactor>(i, j, T_ij, S), kernel);
  const int prior = problem.AddFactor(std::make_unique<Se3PriorFactor>(j, T_prior, S), kernel);
  // Residuals reach ~100 (S up to 20): h = 1e-6 leaves ~1e-8 of round-off,
  // and 1e-6 relative covers the O(h^2) truncation of the curved log.
  EXPECT_JACOBIANS_NEAR(problem, between, 1e-6, 1e-6);
  EXPECT_JACOBIANS_NEAR(problem, prior, 1e-6, 1e-6);
}

TEST(Se3FactorsTest, CentreDistanceJacobianMatchesCentralDifferences) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> angle(0.0, 3.0);
  for (int trial = 0; trial < 40; ++trial) {
    const Vector6d T = RandomPose(angle(rng), 5.0, &rng);
    Problem problem;
    const int pose = problem.AddVariable(Manifold::kSe3, VariableRole::kPose, T.data(), 6);
    const Eigen::Vector3d from(0.5, -1.0, 2.0);
    const int f = problem.AddFactor(std::make_unique<CentreDistanceFactor>(pose, from, 2.0, 100.0));
    EXPECT_JACOBIANS_NEAR(problem, f, 1e-6, 1e-6);
    // r = (100 / 2) (|c - from| - 2).
    const Eigen::Vector3d c = -AngleAxisToRotationMatrix(T.head<3>()).transpose() * T.tail<3>();
    double r = 0.0;
    const double* values[] = {T.data()};
    ASSERT_TRUE(problem.factor(f).Evaluate(values, &r, nullptr));
    EXPECT_NEAR(r, 50.0 * ((c - from).norm() - 2.0), 1e-9);
  }
}

std::vector<RobustKernel> Kernels() {
  RobustKernel none;
  RobustKernel pseudo_huber;
  pseudo_huber.type = LossType::kPseudoHuber;
  pseudo_huber.scale = 1.0;
  pseudo_huber.mode = KernelMode::kPerComponent;
  return {none, pseudo_huber};
}

TEST(Se3FactorsTest, JacobiansMatchCentralDifferencesOnRandomPoses) {
  std::mt19937 rng(2);
  std::uniform_real_distribution<double> angle(0.0, 3.0);
  for (const RobustKernel& kernel : Kernels()) {
    for (int trial = 0; trial < 60; ++trial) {
      const Vector6d T_i = RandomPose(angle(rng), 5.0, &rng);
      const Vector6d T_ij = RandomPose(angle(rng), 2.0, &rng);
      // Small residuals (near the measurement) and large ones (an unrelated pose),
      // keeping |Log E| away from pi, where the log is not differentiable.
      const double noise = trial % 2 == 0 ? 1e-3 : 0.8;
      const Vector6d T_j = Se3Compose(Se3Exp(RandomPose(noise, noise, &rng)), Se3Compose(T_i, T_ij));
      const Vector6d T_prior = Se3Compose(Se3Exp(RandomPose(noise, 3.0 * noise, &rng)), T_j);
      SCOPED_TRACE(::testing::Message() << "trial " << trial << " kernel " << LossTypeName(kernel.type));
      CheckJacobians(T_i, T_j, T_ij, T_prior, RandomSqrtInformation(&rng), kernel);
    }
  }
}

TEST(Se3FactorsTest, JacobiansMatchCentralDifferencesAtEdgeCases) {
  std::mt19937 rng(3);
  const Matrix6d S = RandomSqrtInformation(&rng);
  for (const RobustKernel& kernel : Kernels()) {
    // Everything at the identity: zero residual, small-angle branches.
    CheckJacobians(Vector6d::Zero(), Vector6d::Zero(), Vector6d::Zero(), Vector6d::Zero(), S, kernel);
    // Tiny rotations everywhere.
    for (double angle : {1e-12, 1e-8, 1e-4}) {
      const Vector6d T_i = RandomPose(angle, 1.0, &rng), T_ij = RandomPose(angle, 1.0, &rng);
      const Vector6d T_j = Se3Compose(Se3Exp(RandomPose(angle, 1e-3, &rng)), Se3Compose(T_i, T_ij));
      CheckJacobians(T_i, T_j, T_ij, RandomPose(angle, 1.0, &rng), S, kernel);
    }
    // Poses and measurements near pi (the residual itself stays small).
    for (double angle : {kPi - 1e-3, kPi - 1e-7}) {
      const Vector6d T_i = RandomPose(angle, 4.0, &rng), T_ij = RandomPose(angle, 2.0, &rng);
      const Vector6d T_j = Se3Compose(Se3Exp(RandomPose(0.05, 0.1, &rng)), Se3Compose(T_i, T_ij));
      CheckJacobians(T_i, T_j, T_ij, Se3Compose(Se3Exp(RandomPose(0.1, 0.1, &rng)), T_j), S, kernel);
    }
    // A large residual: rotation error of 2.5 rad, translation error of 10.
    const Vector6d T_i = RandomPose(0.5, 1.0, &rng), T_ij = RandomPose(0.3, 1.0, &rng);
    const Vector6d T_j = Se3Compose(Se3Exp(RandomPose(2.5, 10.0, &rng)), Se3Compose(T_i, T_ij));
    CheckJacobians(T_i, T_j, T_ij, Se3Compose(Se3Exp(RandomPose(2.5, 10.0, &rng)), T_j), S, kernel);
  }
}

TEST(Se3FactorsTest, JacobianBlocksAreOptionalAndOpposite) {
  std::mt19937 rng(4);
  const Vector6d T_i = RandomPose(1.0, 2.0, &rng), T_j = RandomPose(2.0, 2.0, &rng);
  const Se3BetweenFactor factor(0, 1, RandomPose(0.5, 1.0, &rng), RandomSqrtInformation(&rng));
  const double* values[2] = {T_i.data(), T_j.data()};
  Vector6d r_full, r_j_only;
  Jacobian d_i, d_j, d_j_only;
  double* both[2] = {d_i.data(), d_j.data()};
  double* j_only[2] = {nullptr, d_j_only.data()};
  ASSERT_TRUE(factor.Evaluate(values, r_full.data(), both));
  ASSERT_TRUE(factor.Evaluate(values, r_j_only.data(), j_only));
  EXPECT_EQ(r_full, r_j_only);
  EXPECT_EQ(d_j, d_j_only);
  EXPECT_EQ(d_i, -d_j);
}

TEST(Se3FactorsTest, NonFiniteInputReturnsFalse) {
  const Se3BetweenFactor between(0, 1, Vector6d::Zero(), Matrix6d::Identity());
  const Se3PriorFactor prior(0, Vector6d::Zero(), Matrix6d::Identity());
  for (double bad : {std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity()}) {
    for (int k = 0; k < 6; ++k) {
      Vector6d a = Vector6d::Zero(), b = Vector6d::Zero();
      a[k] = bad;
      Vector6d r;
      Jacobian d_i, d_j;
      double* jac[2] = {d_i.data(), d_j.data()};
      const double* ab[2] = {a.data(), b.data()};
      const double* ba[2] = {b.data(), a.data()};
      EXPECT_FALSE(between.Evaluate(ab, r.data(), jac));
      EXPECT_FALSE(between.Evaluate(ba, r.data(), nullptr));
      EXPECT_FALSE(prior.Evaluate(ab, r.data(), jac));
    }
  }
  // A non-finite square-root information gives a non-finite residual: false too.
  Matrix6d S = Matrix6d::Identity();
  S(2, 4) = std::numeric_limits<double>::infinity();
  const Se3PriorFactor bad_prior(0, Vector6d::Zero(), S);
  Vector6d x;
  x << 0.1, 0.2, 0.3, 1.0, 2.0, 3.0;
  const double* values[1] = {x.data()};
  Vector6d r;
  EXPECT_FALSE(bad_prior.Evaluate(values, r.data(), nullptr));
}

}  // namespace
}  // namespace rise
