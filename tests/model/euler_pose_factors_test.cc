// SPDX-License-Identifier: BSD-3-Clause
// EulerPose3BetweenFactor (iSAM 1.6's Pose3d_Pose3d_Factor): conversions,
// zero residual at the true relative pose, angle wrapping, the numerical
// Jacobian against a finer-step difference, and the gimbal lock at pitch =
// +-pi/2 (the Jacobian loses rank there).
#include "rise/model/euler_pose_factors.h"

#include <cmath>
#include <random>

#include <Eigen/Core>
#include <Eigen/SVD>
#include <gtest/gtest.h>

#include "rise/core/se3.h"

namespace rise {
namespace {

constexpr double kPi = 3.14159265358979323846;
using Jacobian = Eigen::Matrix<double, 6, 6, Eigen::RowMajor>;

Vector6d RandomEulerPose(std::mt19937* rng) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Vector6d p;
  p << 3 * u(*rng), 3 * u(*rng), 3 * u(*rng), kPi * u(*rng), 1.4 * u(*rng), kPi * u(*rng);
  return p;
}

Matrix6d SomeSqrtInformation() {
  Matrix6d s = Matrix6d::Zero();
  s.diagonal() << 10, 10, 10, 25, 25, 25;
  s(0, 1) = 0.5;
  s(3, 5) = 1.5;
  return s;
}

// Evaluates r and both Jacobians.
bool EvaluateAll(const EulerPose3BetweenFactor& f, const Vector6d& a, const Vector6d& b, Vector6d* r, Jacobian* Ja,
                 Jacobian* Jb) {
  const double* values[2] = {a.data(), b.data()};
  double* jacobians[2] = {Ja->data(), Jb->data()};
  return f.Evaluate(values, r->data(), jacobians);
}

TEST(EulerPoseTest, ConversionsRoundTripAndMatchSe3Compose) {
  std::mt19937 rng(7);
  for (int trial = 0; trial < 50; ++trial) {
    const Vector6d a = RandomEulerPose(&rng), b = RandomEulerPose(&rng);
    EXPECT_LT((EulerPoseFromSe3(Se3FromEulerPose(a)) - a).norm(), 1e-12);
    const Vector6d between = Se3Compose(Se3Inverse(Se3FromEulerPose(a)), Se3FromEulerPose(b));
    EXPECT_LT((Se3ToMatrix(Se3FromEulerPose(EulerPoseBetween(a, b))) - Se3ToMatrix(between)).norm(), 1e-12);
  }
}

TEST(EulerPose3BetweenFactorTest, ZeroResidualAtTheTrueRelativePose) {
  std::mt19937 rng(11);
  for (int trial = 0; trial < 50; ++trial) {
    const Vector6d a = RandomEulerPose(&rng), b = RandomEulerPose(&rng);
    const EulerPose3BetweenFactor f(0, 1, EulerPoseBetween(a, b), SomeSqrtInformation());
    Vector6d r;
    Jacobian Ja, Jb;
    ASSERT_TRUE(EvaluateAll(f, a, b, &r, &Ja, &Jb));
    EXPECT_LT(r.norm(), 1e-10) << r.transpose();
  }
}

TEST(EulerPose3BetweenFactorTest, WhitensTheWrappedDifference) {
  const Vector6d a = Vector6d::Zero();
  Vector6d b;
  b << 1, 2, 3, kPi - 0.01, 0.2, -kPi + 0.02;
  Vector6d z = b;
  z[3] = -kPi + 0.01;  // 0.02 away across the wrap.
  z[5] = kPi - 0.01;   // 0.03 away across the wrap.
  z[0] = 0.5;
  const Matrix6d S = SomeSqrtInformation();
  const EulerPose3BetweenFactor f(0, 1, z, S);
  Vector6d e;
  e << 0.5, 0, 0, -0.02, 0, 0.03;
  EXPECT_LT((f.Residual(a, b) - S * e).norm(), 1e-9) << f.Residual(a, b).transpose();
  // The Jacobian is fine across the wrap too.
  Vector6d r;
  Jacobian Ja, Jb;
  ASSERT_TRUE(EvaluateAll(f, a, b, &r, &Ja, &Jb));
  EXPECT_LT(Jb.cwiseAbs().maxCoeff(), 1e3);
}

TEST(EulerPose3BetweenFactorTest, NumericalJacobianMatchesAFinerStep) {
  std::mt19937 rng(13);
  std::normal_distribution<double> noise(0.0, 0.1);
  for (int trial = 0; trial < 30; ++trial) {
    const Vector6d a = RandomEulerPose(&rng), b = RandomEulerPose(&rng);
    Vector6d z = EulerPoseBetween(a, b);
    for (int k = 0; k < 6; ++k) z[k] += noise(rng);
    const EulerPose3BetweenFactor f(0, 1, z, SomeSqrtInformation());
    Vector6d r;
    Jacobian J[2];
    ASSERT_TRUE(EvaluateAll(f, a, b, &r, &J[0], &J[1]));
    for (int j = 0; j < 2; ++j) {
      Vector6d x[2] = {a, b};
      Jacobian fine;
      for (int k = 0; k < 6; ++k) {
        // Richardson-extrapolated central differences with h = 1e-4, 5e-5:
        // O(h^4) truncation, far less round-off than a tinier step.
        auto central = [&](double h) {
          Vector6d p[2] = {x[0], x[1]}, m[2] = {x[0], x[1]};
          p[j][k] += h;
          m[j][k] -= h;
          return Vector6d((f.Residual(p[0], p[1]) - f.Residual(m[0], m[1])) / (2 * h));
        };
        fine.col(k) = (4.0 * central(5e-5) - central(1e-4)) / 3.0;
      }
      const double scale = std::max(1.0, fine.cwiseAbs().maxCoeff());
      EXPECT_LT((J[j] - fine).cwiseAbs().maxCoeff(), 1e-6 * scale) << "variable " << j << "\n"
                                                                     << J[j] << "\n\n"
                                                                     << fine;
    }
  }
}

// sigma_min / sigma_max of the yaw and roll columns of d r / d pose_j.
double YawRollConditioning(double pitch) {
  Vector6d b;
  b << 1.0, -2.0, 0.5, 0.7, pitch, -0.4;
  Vector6d a = b;  // a nearby pose, so the relative rotation is small.
  a[3] += 0.05, a[4] -= 0.03, a[5] += 0.02, a[0] -= 0.3;
  const EulerPose3BetweenFactor f(0, 1, EulerPoseBetween(a, b), SomeSqrtInformation());
  Vector6d r;
  Jacobian Ja, Jb;
  EXPECT_TRUE(EvaluateAll(f, a, b, &r, &Ja, &Jb));
  Eigen::Matrix<double, 6, 2> yaw_roll;
  yaw_roll << Jb.col(3), Jb.col(5);
  const Eigen::Vector2d s = Eigen::JacobiSVD<Eigen::Matrix<double, 6, 2>>(yaw_roll).singularValues();
  return s[1] / s[0];
}

TEST(EulerPose3BetweenFactorTest, GimbalLockMakesTheYawAndRollColumnsDependent) {
  EXPECT_GT(YawRollConditioning(0.3), 0.5);
  EXPECT_GT(YawRollConditioning(-0.8), 0.3);
  // Near pitch = +-pi/2 the rotation depends on yaw -/+ roll only.
  EXPECT_LT(YawRollConditioning(kPi / 2 - 1e-7), 1e-6);
  EXPECT_LT(YawRollConditioning(-kPi / 2 + 1e-7), 1e-6);
}

TEST(EulerPose3BetweenFactorTest, RejectsNonFiniteInput) {
  Vector6d a = Vector6d::Zero(), b = Vector6d::Zero();
  b[4] = std::nan("");
  const EulerPose3BetweenFactor f(0, 1, Vector6d::Zero(), Matrix6d::Identity());
  Vector6d r;
  Jacobian Ja, Jb;
  EXPECT_FALSE(EvaluateAll(f, a, b, &r, &Ja, &Jb));
}

}  // namespace
}  // namespace rise
