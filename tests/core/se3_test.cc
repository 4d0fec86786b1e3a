// SPDX-License-Identifier: BSD-3-Clause
// Property suite for the SE(3) helpers (STYLE.md 5, "Lie groups"): Exp against
// the 4x4 matrix exponential, Exp(Log T) = T and Log(Exp xi) = xi on every
// branch (tiny angles, both sides of the series switch at |phi| = 1, near pi),
// composition and inverse, the adjoint identity, the left and right Jacobians
// against central differences and against their inverses, agreement with
// Problem::Plus for Manifold::kSe3, and roll/pitch/yaw both ways.
#include "rise/core/se3.h"

#include <cmath>
#include <random>
#include <unsupported/Eigen/MatrixFunctions>
#include <vector>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "rise/core/so3.h"
#include "rise/model/problem.h"

#include "testing/eigen_helpers.h"

namespace rise {
namespace {

constexpr double kPi = 3.14159265358979323846;

using testing::RandomUnit;

// Rotation angles covering every branch: tiny, the series range, both sides of
// the switch at 1, the closed forms and the approach to pi.
std::vector<double> TestAngles(std::mt19937* rng) {
  std::vector<double> angles = {0.0,
                                1e-300,
                                1e-12,
                                1e-8,
                                1e-6,
                                1e-4,
                                1e-2,
                                0.3,
                                1.0 - 1e-12,
                                1.0,
                                1.0 + 1e-12,
                                1.5,
                                2.5,
                                3.0,
                                kPi - 1e-3,
                                kPi - 1e-6,
                                kPi - 1e-9};
  std::uniform_real_distribution<double> uniform(1e-3, kPi - 1e-3);
  for (int i = 0; i < 30; ++i) angles.push_back(uniform(*rng));
  return angles;
}

Vector6d Twist(double theta, std::mt19937* rng, double rho_scale = 2.0) {
  Vector6d xi;
  xi << theta * RandomUnit(rng), rho_scale * RandomUnit(rng);
  return xi;
}

using testing::MaxAbs;

Eigen::Matrix4d TwistMatrix(const Vector6d& xi) {
  Eigen::Matrix4d X = Eigen::Matrix4d::Zero();
  X.topLeftCorner<3, 3>() = Hat(xi.head<3>());
  X.topRightCorner<3, 1>() = xi.tail<3>();
  return X;
}

// Central differences of f: R^6 -> R^6 at 0.
template <typename F>
Matrix6d NumericJacobian(const F& f, double h = 1e-6) {
  Matrix6d J;
  for (int k = 0; k < 6; ++k) {
    Vector6d e = Vector6d::Zero();
    e[k] = h;
    J.col(k) = (f(e) - f(-e)) / (2.0 * h);
  }
  return J;
}

TEST(Se3Test, ExpMatchesTheMatrixExponential) {
  std::mt19937 rng(1);
  for (double theta : TestAngles(&rng)) {
    const Vector6d xi = Twist(theta, &rng);
    const Eigen::Matrix4d expected = TwistMatrix(xi).exp();
    EXPECT_LT(MaxAbs(Se3ToMatrix(Se3Exp(xi)) - expected), 1e-13) << "theta " << theta;
  }
  EXPECT_EQ(Se3Exp(Vector6d::Zero()), Vector6d::Zero());
  EXPECT_EQ(Se3Log(Vector6d::Zero()), Vector6d::Zero());
}

TEST(Se3Test, LogOfExpIsIdentityOnEveryBranch) {
  std::mt19937 rng(2);
  for (double theta : TestAngles(&rng)) {
    for (double rho_scale : {1e-9, 1.0, 100.0}) {
      const Vector6d xi = Twist(theta, &rng, rho_scale);
      const Vector6d back = Se3Log(Se3Exp(xi));
      // Rotation: relative accuracy for small angles, a few ulp of pi otherwise.
      const double tol_phi = theta < 1e-3 ? 1e-14 * theta + 1e-300 : 1e-14;
      EXPECT_LE((back.head<3>() - xi.head<3>()).norm(), tol_phi) << "theta " << theta;
      // Translation: J_l^-1 J_l = I to a few ulp, scaled by |rho| (its condition
      // grows like 1 / (pi - theta) only near 2 pi, not reached here).
      EXPECT_LE((back.tail<3>() - xi.tail<3>()).norm(), 1e-13 * rho_scale) << "theta " << theta;
    }
  }
}

TEST(Se3Test, ExpOfLogIsIdentityForAnyAngleAxis) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> angle(0.0, 3.0 * kPi);
  for (int i = 0; i < 200; ++i) {
    Vector6d pose;
    pose << angle(rng) * RandomUnit(&rng), 10.0 * RandomUnit(&rng);
    const Vector6d xi = Se3Log(pose);
    EXPECT_LE(xi.head<3>().norm(), kPi + 1e-15);
    EXPECT_LT(MaxAbs(Se3ToMatrix(Se3Exp(xi)) - Se3ToMatrix(pose)), 1e-13) << pose.transpose();
  }
}

TEST(Se3Test, ComposeAndInverseMatchMatrices) {
  std::mt19937 rng(4);
  for (double theta : TestAngles(&rng)) {
    const Vector6d a = Se3Exp(Twist(theta, &rng)), b = Se3Exp(Twist(kPi - theta, &rng));
    EXPECT_LT(MaxAbs(Se3ToMatrix(Se3Compose(a, b)) - Se3ToMatrix(a) * Se3ToMatrix(b)), 1e-13);
    EXPECT_LT(MaxAbs(Se3ToMatrix(Se3Inverse(a)) - Se3ToMatrix(a).inverse()), 1e-13);
    EXPECT_LT(MaxAbs(Se3Compose(a, Se3Inverse(a))), 1e-14);
    const Eigen::Vector3d x(0.3, -2.0, 5.0);
    EXPECT_LT((Se3Transform(a, x) - (Se3ToMatrix(a) * x.homogeneous()).head<3>()).norm(), 1e-13);
  }
}

TEST(Se3Test, AdjointConjugatesTheExponential) {
  std::mt19937 rng(5);
  for (double theta : TestAngles(&rng)) {
    const Vector6d T = Se3Exp(Twist(theta, &rng, 5.0));
    const Vector6d xi = Twist(0.7, &rng, 0.5);
    const Eigen::Matrix4d lhs = Se3ToMatrix(Se3Compose(Se3Compose(T, Se3Exp(xi)), Se3Inverse(T)));
    const Eigen::Matrix4d rhs = Se3ToMatrix(Se3Exp(Se3Adjoint(T) * xi));
    EXPECT_LT(MaxAbs(lhs - rhs), 1e-12) << "theta " << theta;
  }
}

TEST(Se3Test, JacobiansOfExpMatchCentralDifferences) {
  std::mt19937 rng(6);
  for (double theta : TestAngles(&rng)) {
    if (theta > kPi - 1e-3) continue;  // Log's cut at pi would break the differences.
    const Vector6d xi = Twist(theta, &rng, 3.0);
    const Vector6d T = Se3Exp(xi);
    const Vector6d T_inv = Se3Inverse(T);
    // Exp(xi + e) = Exp(J_l e) Exp(xi) = Exp(xi) Exp(J_r e).
    const Matrix6d left = NumericJacobian([&](const Vector6d& e) { return Se3Log(Se3Compose(Se3Exp(xi + e), T_inv)); });
    const Matrix6d right =
        NumericJacobian([&](const Vector6d& e) { return Se3Log(Se3Compose(T_inv, Se3Exp(xi + e))); });
    EXPECT_LT(MaxAbs(Se3LeftJacobian(xi) - left), 1e-8) << "theta " << theta;
    EXPECT_LT(MaxAbs(Se3RightJacobian(xi) - right), 1e-8) << "theta " << theta;
    // Log(Exp(e) T) = xi + J_l^-1 e, Log(T Exp(e)) = xi + J_r^-1 e.
    const Matrix6d left_log = NumericJacobian([&](const Vector6d& e) { return Se3Log(Se3Compose(Se3Exp(e), T)); });
    const Matrix6d right_log = NumericJacobian([&](const Vector6d& e) { return Se3Log(Se3Compose(T, Se3Exp(e))); });
    EXPECT_LT(MaxAbs(Se3LeftJacobianInverse(xi) - left_log), 1e-8) << "theta " << theta;
    EXPECT_LT(MaxAbs(Se3RightJacobianInverse(xi) - right_log), 1e-8) << "theta " << theta;
  }
}

TEST(Se3Test, JacobiansTimesInversesAreIdentity) {
  std::mt19937 rng(7);
  for (double theta : TestAngles(&rng)) {
    const Vector6d xi = Twist(theta, &rng, 4.0);
    EXPECT_LT(MaxAbs(Se3LeftJacobian(xi) * Se3LeftJacobianInverse(xi) - Matrix6d::Identity()), 1e-13)
        << "theta " << theta;
    EXPECT_LT(MaxAbs(Se3RightJacobian(xi) * Se3RightJacobianInverse(xi) - Matrix6d::Identity()), 1e-13)
        << "theta " << theta;
    // J_r(xi) = Ad(Exp(-xi)) J_l(xi).
    EXPECT_LT(MaxAbs(Se3RightJacobian(xi) - Se3Adjoint(Se3Exp(-xi)) * Se3LeftJacobian(xi)), 1e-13) << "theta " << theta;
  }
}

TEST(Se3Test, SeriesAndClosedFormsAgreeAcrossTheSwitch) {
  // Both sides of |phi| = 1 must agree to rounding: no cancellation just above
  // the switch, no truncation just below it. The two angles are adjacent
  // doubles around the switch, so any real difference is far below 1e-14.
  std::mt19937 rng(8);
  for (int i = 0; i < 20; ++i) {
    const Eigen::Vector3d axis = RandomUnit(&rng), rho = 3.0 * RandomUnit(&rng);
    double s_below = 1.0, s_above = 1.0;
    while ((s_below * axis).squaredNorm() >= 1.0) s_below = std::nextafter(s_below, 0.0);
    while ((s_above * axis).squaredNorm() < 1.0) s_above = std::nextafter(s_above, 2.0);
    Vector6d below, above;
    below << s_below * axis, rho;
    above << s_above * axis, rho;
    EXPECT_LT(MaxAbs(Se3LeftJacobian(below) - Se3LeftJacobian(above)), 2e-14);
    EXPECT_LT(MaxAbs(Se3LeftJacobianInverse(below) - Se3LeftJacobianInverse(above)), 2e-14);
  }
}

TEST(Se3Test, ExpAgreesWithProblemPlus) {
  std::mt19937 rng(9);
  for (double theta : TestAngles(&rng)) {
    const Vector6d x = Se3Exp(Twist(theta, &rng, 4.0));
    const Vector6d delta = Twist(0.01 + 0.3 * theta, &rng, 0.7);
    Vector6d out;
    Problem::Plus(Manifold::kSe3, 6, x.data(), delta.data(), out.data());
    EXPECT_LT(MaxAbs(Se3ToMatrix(out) - Se3ToMatrix(Se3Compose(Se3Exp(delta), x))), 1e-13) << "theta " << theta;
  }
}

TEST(Se3Test, RollPitchYawRoundTrip) {
  std::mt19937 rng(10);
  std::uniform_real_distribution<double> full(-kPi + 1e-9, kPi);
  std::uniform_real_distribution<double> half(-0.5 * kPi + 1e-6, 0.5 * kPi - 1e-6);
  for (int i = 0; i < 200; ++i) {
    const double roll = full(rng), pitch = half(rng), yaw = full(rng);
    const Eigen::Matrix3d R = RollPitchYawToRotationMatrix(roll, pitch, yaw);
    const double cr = std::cos(roll), sr = std::sin(roll), cp = std::cos(pitch), sp = std::sin(pitch),
                 cy = std::cos(yaw), sy = std::sin(yaw);
    Eigen::Matrix3d Rx, Ry, Rz;
    Rx << 1, 0, 0, 0, cr, -sr, 0, sr, cr;
    Ry << cp, 0, sp, 0, 1, 0, -sp, 0, cp;
    Rz << cy, -sy, 0, sy, cy, 0, 0, 0, 1;
    EXPECT_LT(MaxAbs(R - Rz * Ry * Rx), 1e-15);
    const Eigen::Vector3d rpy = RotationMatrixToRollPitchYaw(R);
    EXPECT_NEAR(rpy[0], roll, 1e-9);
    EXPECT_NEAR(rpy[1], pitch, 1e-9);
    EXPECT_NEAR(rpy[2], yaw, 1e-9);
  }
  // Small angles: R = I + [roll pitch yaw]x to first order, the reading EDGE3 uses.
  const Eigen::Vector3d small(1e-7, -2e-7, 3e-7);
  EXPECT_LT((RotationMatrixToAngleAxis(RollPitchYawToRotationMatrix(small[0], small[1], small[2])) - small).norm(),
            1e-13);
  // Gimbal lock: the angles are not unique, the rotation is.
  for (double pitch : {0.5 * kPi, -0.5 * kPi}) {
    const Eigen::Matrix3d R = RollPitchYawToRotationMatrix(0.4, pitch, -1.1);
    const Eigen::Vector3d rpy = RotationMatrixToRollPitchYaw(R);
    EXPECT_LT(MaxAbs(RollPitchYawToRotationMatrix(rpy[0], rpy[1], rpy[2]) - R), 1e-12);
  }
}

}  // namespace
}  // namespace rise
