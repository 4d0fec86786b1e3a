// SPDX-License-Identifier: BSD-3-Clause
// Property suite for the SO(3) helpers (STYLE.md 5, "Lie groups"): exp against
// two independent references, exp(log(R)) = R, log(exp(w)) = w across every
// branch (|w| < 1e-8, the Taylor threshold 1e-4, near pi), LeftPlus as
// composition, and the left Jacobian and its inverse.
#include "rise/core/so3.h"

#include <cmath>
#include <random>
#include <unsupported/Eigen/MatrixFunctions>
#include <vector>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "testing/eigen_helpers.h"
#include "testing/numeric_jacobian.h"

namespace rise {
namespace {

constexpr double kPi = 3.14159265358979323846;

using testing::RandomUnit;

// Angles covering every branch of the implementation: the small-angle Taylor
// branch (theta^2 < 1e-8), both sides of its threshold theta = 1e-4, the
// generic range and the approach to pi.
std::vector<double> TestAngles(std::mt19937* rng) {
  std::vector<double> angles = {1e-300,
                                1e-20,
                                1e-12,
                                1e-9,
                                3e-9,
                                1e-8,
                                1e-6,
                                1e-5,
                                1e-4 * (1.0 - 1e-12),
                                1e-4,
                                1e-4 * (1.0 + 1e-12),
                                1e-4 * (1.0 + 1e-6),
                                2e-4,
                                1e-3,
                                0.1,
                                1.0,
                                2.0,
                                3.0,
                                kPi - 1e-3,
                                kPi - 1e-6,
                                kPi - 1e-9,
                                kPi - 1e-12};
  std::uniform_real_distribution<double> uniform(1e-3, kPi - 1e-3);
  for (int i = 0; i < 40; ++i) angles.push_back(uniform(*rng));
  std::uniform_real_distribution<double> exponent(-12.0, -3.0);
  for (int i = 0; i < 10; ++i) angles.push_back(std::pow(10.0, exponent(*rng)));        // small
  for (int i = 0; i < 10; ++i) angles.push_back(kPi - std::pow(10.0, exponent(*rng)));  // near pi
  return angles;
}

using testing::MaxAbs;

TEST(So3Test, HatIsTheCrossProduct) {
  std::mt19937 rng(1);
  for (int i = 0; i < 20; ++i) {
    const Eigen::Vector3d w = 3.0 * RandomUnit(&rng), v = 2.0 * RandomUnit(&rng);
    EXPECT_LT((Hat(w) * v - w.cross(v)).norm(), 1e-15);
    EXPECT_EQ(Hat(w) + Hat(w).transpose(), Eigen::Matrix3d::Zero());
  }
}

TEST(So3Test, ExpMatchesEigenAngleAxisAndMatrixExponential) {
  std::mt19937 rng(2);
  for (double theta : TestAngles(&rng)) {
    const Eigen::Vector3d axis = RandomUnit(&rng);
    const Eigen::Vector3d w = theta * axis;
    const Eigen::Matrix3d R = AngleAxisToRotationMatrix(w);
    const Eigen::Matrix3d R_eigen = Eigen::AngleAxisd(theta, axis).toRotationMatrix();
    const Eigen::Matrix3d R_expm = Hat(w).exp();
    // Entries are O(1): a few ulp of absolute error is all the formulas allow.
    EXPECT_LT(MaxAbs(R - R_eigen), 1e-15) << "theta " << theta;
    EXPECT_LT(MaxAbs(R - R_expm), 1e-14) << "theta " << theta;
    EXPECT_LT(MaxAbs(R * R.transpose() - Eigen::Matrix3d::Identity()), 1e-15) << "theta " << theta;
    EXPECT_NEAR(R.determinant(), 1.0, 1e-15) << "theta " << theta;
    // Quaternion and matrix agree (and the quaternion is unit).
    const Eigen::Quaterniond q = AngleAxisToQuaternion(w);
    EXPECT_NEAR(q.norm(), 1.0, 1e-15) << "theta " << theta;
    EXPECT_LT(MaxAbs(q.toRotationMatrix() - R), 1e-15) << "theta " << theta;
    // Near identity the deviation I - R = -sin(theta) [a]x + ... must be relative-accurate too.
    if (theta < 1e-3) {
      const Eigen::Matrix3d expected_skew = std::sin(theta) * Hat(axis);
      EXPECT_LE(MaxAbs(0.5 * (R - R.transpose()) - expected_skew), 1e-14 * theta) << "theta " << theta;
    }
  }
}

TEST(So3Test, ExpOfZeroIsExactlyIdentity) {
  EXPECT_EQ(AngleAxisToRotationMatrix(Eigen::Vector3d::Zero()), Eigen::Matrix3d::Identity());
  const Eigen::Quaterniond q = AngleAxisToQuaternion(Eigen::Vector3d::Zero());
  EXPECT_EQ(q.w(), 1.0);
  EXPECT_EQ(q.vec(), Eigen::Vector3d::Zero());
  EXPECT_EQ(QuaternionToAngleAxis(Eigen::Quaterniond::Identity()), Eigen::Vector3d::Zero());
  EXPECT_EQ(RotationMatrixToAngleAxis(Eigen::Matrix3d::Identity()), Eigen::Vector3d::Zero());
}

TEST(So3Test, LogOfExpIsIdentityOnEveryBranch) {
  std::mt19937 rng(3);
  for (double theta : TestAngles(&rng)) {
    const Eigen::Vector3d w = theta * RandomUnit(&rng);
    const Eigen::Vector3d from_quaternion = QuaternionToAngleAxis(AngleAxisToQuaternion(w));
    const Eigen::Vector3d from_matrix = RotationMatrixToAngleAxis(AngleAxisToRotationMatrix(w));
    // Small angles: the log is relative-accurate (a few ulp of |w|). Larger
    // angles: absolute accuracy of a few ulp of pi. Near pi the matrix path
    // recovers pi - theta from the antisymmetric part, still ~1e-15 absolute.
    const double tol = theta < 1e-3 ? 1e-14 * theta : 1e-14;
    EXPECT_LE((from_quaternion - w).norm(), tol) << "theta " << theta;
    EXPECT_LE((from_matrix - w).norm(), tol) << "theta " << theta;
    EXPECT_LE(from_matrix.norm(), kPi);
  }
}

TEST(So3Test, LogFoldsAnglesBeyondPiIntoZeroToPi) {
  std::mt19937 rng(4);
  for (double theta : {kPi + 1e-6, 4.0, 5.0, 2.0 * kPi - 0.1}) {
    const Eigen::Vector3d axis = RandomUnit(&rng);
    const Eigen::Vector3d w = RotationMatrixToAngleAxis(AngleAxisToRotationMatrix(theta * axis));
    EXPECT_LE(w.norm(), kPi);
    EXPECT_LT((w - (theta - 2.0 * kPi) * axis).norm(), 1e-13) << "theta " << theta;
  }
}

TEST(So3Test, LogAtExactlyPiReturnsEitherAxisSign) {
  std::mt19937 rng(5);
  for (int i = 0; i < 20; ++i) {
    const Eigen::Vector3d w = kPi * RandomUnit(&rng);
    const Eigen::Matrix3d R = AngleAxisToRotationMatrix(w);
    const Eigen::Vector3d log_w = RotationMatrixToAngleAxis(R);
    // Exp(pi a) = Exp(-pi a): either sign is the right answer.
    EXPECT_LT(std::min((log_w - w).norm(), (log_w + w).norm()), 1e-14);
    EXPECT_LT(MaxAbs(AngleAxisToRotationMatrix(log_w) - R), 1e-15);
  }
}

TEST(So3Test, ExpOfLogIsIdentityForRandomRotations) {
  std::mt19937 rng(6);
  std::normal_distribution<double> normal(0.0, 1.0);
  for (int i = 0; i < 200; ++i) {
    // Haar-random rotation: a normalized Gaussian quaternion.
    Eigen::Quaterniond q(normal(rng), normal(rng), normal(rng), normal(rng));
    q.normalize();
    const Eigen::Matrix3d R = q.toRotationMatrix();
    // O(1) entries through two conversions: ~10 ulp.
    EXPECT_LT(MaxAbs(AngleAxisToRotationMatrix(RotationMatrixToAngleAxis(R)) - R), 2e-15);
    EXPECT_LT(MaxAbs(AngleAxisToQuaternion(QuaternionToAngleAxis(q)).toRotationMatrix() - R), 2e-15);
    // q and -q are the same rotation.
    Eigen::Quaterniond minus_q = q;
    minus_q.coeffs() = -q.coeffs();
    EXPECT_LT((QuaternionToAngleAxis(minus_q) - QuaternionToAngleAxis(q)).norm(), 1e-15);
  }
  // Near identity and near pi, where the log has its special branches.
  for (double theta : {1e-14, 1e-10, 1e-6, 1e-4, kPi - 1e-10, kPi - 1e-6}) {
    const Eigen::Matrix3d R = Eigen::AngleAxisd(theta, RandomUnit(&rng)).toRotationMatrix();
    EXPECT_LT(MaxAbs(AngleAxisToRotationMatrix(RotationMatrixToAngleAxis(R)) - R), 2e-15) << "theta " << theta;
  }
}

TEST(So3Test, QuaternionToAngleAxisNormalizesItsInput) {
  const Eigen::Vector3d w(0.3, -0.2, 0.5);
  Eigen::Quaterniond q = AngleAxisToQuaternion(w);
  q.coeffs() *= 3.0;
  EXPECT_LT((QuaternionToAngleAxis(q) - w).norm(), 1e-15);
}

TEST(So3Test, LeftPlusIsLeftComposition) {
  std::mt19937 rng(7);
  const std::vector<double> angles = TestAngles(&rng);
  std::uniform_int_distribution<int> pick(0, static_cast<int>(angles.size()) - 1);
  for (int i = 0; i < 300; ++i) {
    const Eigen::Vector3d w = angles[pick(rng)] * RandomUnit(&rng);
    const Eigen::Vector3d dw = angles[pick(rng)] * RandomUnit(&rng);
    const Eigen::Vector3d sum = LeftPlus(w, dw);
    const Eigen::Matrix3d expected = AngleAxisToRotationMatrix(dw) * AngleAxisToRotationMatrix(w);
    EXPECT_LT(MaxAbs(AngleAxisToRotationMatrix(sum) - expected), 2e-15)
        << "w " << w.transpose() << " dw " << dw.transpose();
    EXPECT_LE(sum.norm(), kPi);
  }
  // Identities, relative-accurate for small arguments.
  for (double theta : {1e-12, 1e-6, 0.5, 3.0}) {
    const Eigen::Vector3d w = theta * RandomUnit(&rng);
    EXPECT_LE((LeftPlus(w, Eigen::Vector3d::Zero()) - w).norm(), 1e-15 * theta);
    EXPECT_LE((LeftPlus(Eigen::Vector3d::Zero(), w) - w).norm(), 1e-15 * theta);
    EXPECT_LE(LeftPlus(w, -w).norm(), 1e-15 * theta);
  }
}

// Log(Exp(w + e) Exp(w)^T): the left tangent of the additive change e.
Eigen::Vector3d LeftDifference(const Eigen::Vector3d& w, const Eigen::Vector3d& e) {
  return RotationMatrixToAngleAxis(AngleAxisToRotationMatrix(w + e) * AngleAxisToRotationMatrix(w).transpose());
}

TEST(So3Test, LeftJacobianMatchesCentralDifferences) {
  std::mt19937 rng(8);
  for (double theta : TestAngles(&rng)) {
    const Eigen::Vector3d w = theta * RandomUnit(&rng);
    const double h = 1e-6;
    Eigen::Matrix3d numeric;
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3d e = h * Eigen::Vector3d::Unit(k);
      numeric.col(k) = (LeftDifference(w, e) - LeftDifference(w, -e)) / (2.0 * h);
    }
    // Round-off eps / h ~ 1e-10; truncation h^2 |J'''| ~ 1e-12 for |w| <= pi.
    EXPECT_TRUE(testing::MatricesNear(LeftJacobian(w), numeric, 1e-8, 1e-9, "J_l")) << "theta " << theta;
  }
}

TEST(So3Test, LeftJacobianErrorIsSecondOrder) {
  std::mt19937 rng(9);
  for (double theta : TestAngles(&rng)) {
    const Eigen::Vector3d w = theta * RandomUnit(&rng);
    const Eigen::Vector3d u = RandomUnit(&rng);
    const Eigen::Matrix3d J = LeftJacobian(w);
    for (double eps : {1e-2, 1e-3, 1e-4, 1e-5}) {
      const Eigen::Vector3d e = eps * u;
      // Exp(w + e) vs Exp(J_l e) Exp(w): the residual rotation's angle.
      const Eigen::Matrix3d residual = AngleAxisToRotationMatrix(w + e) *
                                       (AngleAxisToRotationMatrix(J * e) * AngleAxisToRotationMatrix(w)).transpose();
      const double err = RotationMatrixToAngleAxis(residual).norm();
      // The second-order term of the BCH series is below |w| |e|^2 / 2 <= 2 |e|^2
      // for |w| <= pi; 1e-15 covers round-off.
      EXPECT_LE(err, 2.0 * eps * eps + 1e-15) << "theta " << theta << " eps " << eps;
    }
  }
}

TEST(So3Test, LeftJacobianInverseInvertsLeftJacobian) {
  std::mt19937 rng(10);
  for (double theta : TestAngles(&rng)) {
    const Eigen::Vector3d w = theta * RandomUnit(&rng);
    const Eigen::Matrix3d J = LeftJacobian(w), J_inv = LeftJacobianInverse(w);
    // cond(J_l) <= ~3 for |w| <= pi, so the products are I to a few ulp times
    // the entries' O(1) size (this caught a cancellation in J_l^-1 for
    // theta in [1e-4, 0.05), fixed with the half-angle form and a longer series).
    EXPECT_LT(MaxAbs(J_inv * J - Eigen::Matrix3d::Identity()), 1e-14) << "theta " << theta;
    EXPECT_LT(MaxAbs(J * J_inv - Eigen::Matrix3d::Identity()), 1e-14) << "theta " << theta;
  }
}

// Long-double references, free of the 1 - cos(theta) cancellation: Taylor
// series below theta = 0.1 (truncation < 1e-19), half-angle forms above.
using Matrix3ld = Eigen::Matrix<long double, 3, 3>;

Matrix3ld HatLd(const Eigen::Vector3d& w) { return Hat(w).cast<long double>(); }

Matrix3ld ReferenceLeftJacobian(const Eigen::Vector3d& w) {
  const long double theta = w.cast<long double>().norm(), t2 = theta * theta;
  long double a, b;  // J_l = I + a W + b W^2.
  if (theta < 0.1L) {
    a = 1.0L / 2 - t2 / 24 + t2 * t2 / 720 - t2 * t2 * t2 / 40320 + t2 * t2 * t2 * t2 / 3628800;
    b = 1.0L / 6 - t2 / 120 + t2 * t2 / 5040 - t2 * t2 * t2 / 362880 + t2 * t2 * t2 * t2 / 39916800;
  } else {
    const long double s = std::sin(theta / 2);
    a = 2 * s * s / t2;
    b = (theta - std::sin(theta)) / (t2 * theta);
  }
  const Matrix3ld W = HatLd(w);
  return Matrix3ld::Identity() + a * W + b * W * W;
}

Matrix3ld ReferenceLeftJacobianInverse(const Eigen::Vector3d& w) {
  const long double theta = w.cast<long double>().norm(), t2 = theta * theta;
  long double c;  // J_l^-1 = I - W/2 + c W^2, c = (1 - (theta/2) cot(theta/2)) / theta^2.
  if (theta < 0.1L) {
    c = 1.0L / 12 + t2 / 720 + t2 * t2 / 30240 + t2 * t2 * t2 / 1209600 + t2 * t2 * t2 * t2 / 47900160;
  } else {
    c = (1 - (theta / 2) * std::cos(theta / 2) / std::sin(theta / 2)) / t2;
  }
  const Matrix3ld W = HatLd(w);
  return Matrix3ld::Identity() - W / 2 + c * W * W;
}

double MaxAbsDiff(const Eigen::Matrix3d& m, const Matrix3ld& reference) {
  return static_cast<double>((m.cast<long double>() - reference).cwiseAbs().maxCoeff());
}

// so3.h promises a few ulp everywhere. Entries are O(1) (|J_l| <= 2 for
// |w| <= pi), so the bound is 1e-15 absolute (~5 ulp of 1).
TEST(So3Test, LeftJacobianMatchesHighPrecisionReference) {
  std::mt19937 rng(12);
  for (double theta : TestAngles(&rng)) {
    const Eigen::Vector3d w = theta * RandomUnit(&rng);
    // Just above the Taylor threshold (theta = 1e-4 .. 1e-2), a = (1 - cos theta)
    // / theta^2 would lose ~eps / theta^2 to cancellation (1e-12 in J_l at
    // theta = 1e-4); so3.cc uses 2 sin^2(theta/2) / theta^2.
    EXPECT_LT(MaxAbsDiff(LeftJacobian(w), ReferenceLeftJacobian(w)), 1e-15) << "theta " << theta;
  }
}

TEST(So3Test, LeftJacobianInverseMatchesHighPrecisionReference) {
  std::mt19937 rng(13);
  for (double theta : TestAngles(&rng)) {
    const Eigen::Vector3d w = theta * RandomUnit(&rng);
    // For theta in [1e-4, 0.1), 1 - 0.5 theta sin(theta) / (1 - cos(theta))
    // would cancel to ~eps / theta^2 (5e-9 at theta = 1e-4); so3.cc uses a
    // series below 1e-2 and the half-angle form above.
    EXPECT_LT(MaxAbsDiff(LeftJacobianInverse(w), ReferenceLeftJacobianInverse(w)), 1e-15) << "theta " << theta;
  }
}

TEST(So3Test, LeftJacobianInverseMatchesLogDerivative) {
  // d Log(Exp(dw) Exp(w)) / d dw at dw = 0 is J_l(w)^-1.
  std::mt19937 rng(11);
  for (double theta : TestAngles(&rng)) {
    if (theta > kPi - 1e-3) continue;  // The log is not differentiable across pi.
    const Eigen::Vector3d w = theta * RandomUnit(&rng);
    const double h = 1e-6;
    Eigen::Matrix3d numeric;
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3d e = h * Eigen::Vector3d::Unit(k);
      numeric.col(k) = (LeftPlus(w, e) - LeftPlus(w, -e)) / (2.0 * h);
    }
    EXPECT_TRUE(testing::MatricesNear(LeftJacobianInverse(w), numeric, 1e-7, 1e-8, "J_l^-1")) << "theta " << theta;
  }
}

}  // namespace
}  // namespace rise
