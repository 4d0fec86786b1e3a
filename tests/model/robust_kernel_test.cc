// SPDX-License-Identifier: BSD-3-Clause
// Robust kernels (STYLE.md 5): rho(0) = 0 and rho'(0) = 1; rho' and rho'' against
// finite differences on both sides of b^2; the weight w = sqrt(rho(s) / s)
// exact from s = 1e-30 to 1e12 and its derivative; Robustify's rescaled
// residual and Jacobian (alone and through Problem::Linearize with a
// BalReprojectionFactor, residual near 0 included); Validate; names.
#include "rise/model/robust_kernel.h"

#include <cmath>
#include <limits>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <gtest/gtest.h>

#include "rise/core/camera.h"
#include "rise/model/bal_reprojection_factor.h"
#include "rise/model/problem.h"

#include "testing/numeric_jacobian.h"

namespace rise {
namespace {

const LossType kAllTypes[] = {LossType::kNone, LossType::kHuber, LossType::kPseudoHuber, LossType::kCauchy};
const double kScales[] = {0.5, 1.0, 3.0, 20.0};

RobustKernel Kernel(LossType type, double scale, KernelMode mode = KernelMode::kPerBlock) {
  RobustKernel k;
  k.type = type;
  k.scale = scale;
  k.mode = mode;
  return k;
}

std::string Name(const RobustKernel& k) {
  return std::string(LossTypeName(k.type)) + " b=" + std::to_string(k.scale) +
         (k.mode == KernelMode::kPerBlock ? " per block" : " per component");
}

// The header's formulas, written independently (and naively: only used where
// they do not cancel).
double ReferenceRho(const RobustKernel& k, double s) {
  const double b = k.scale, b2 = b * b;
  switch (k.type) {
    case LossType::kNone:
      return s;
    case LossType::kHuber:
      return s <= b2 ? s : 2.0 * b * std::sqrt(s) - b2;
    case LossType::kPseudoHuber:
      return 2.0 * b2 * (std::sqrt(1.0 + s / b2) - 1.0);
    case LossType::kCauchy:
      return b2 * std::log(1.0 + s / b2);
  }
  return std::numeric_limits<double>::quiet_NaN();
}

// s values relative to b^2 on both sides of the scale (Huber's kink at s = b^2).
const double kRelativeS[] = {1e-3, 0.1, 0.5, 0.9, 0.99, 1.01, 1.1, 2.0, 10.0, 1e3};

TEST(RobustKernelTest, ZeroCostAndUnitSlopeAtTheOrigin) {
  for (LossType type : kAllTypes) {
    for (double b : kScales) {
      const RobustKernel k = Kernel(type, b);
      double rho[3];
      k.Evaluate(0.0, rho);
      EXPECT_EQ(rho[0], 0.0) << Name(k);
      EXPECT_EQ(rho[1], 1.0) << Name(k);
      EXPECT_EQ(k.Rho(0.0), 0.0) << Name(k);
    }
  }
}

TEST(RobustKernelTest, MatchesTheDocumentedFormulas) {
  for (LossType type : kAllTypes) {
    for (double b : kScales) {
      const RobustKernel k = Kernel(type, b);
      for (double rel : kRelativeS) {
        const double s = rel * b * b;
        // The naive formulas lose ~eps / (s / b^2) to cancellation at s = 1e-3 b^2.
        EXPECT_NEAR(k.Rho(s), ReferenceRho(k, s), 1e-12 * ReferenceRho(k, s)) << Name(k) << " s " << s;
      }
    }
  }
}

TEST(RobustKernelTest, DerivativesMatchCentralDifferencesOnBothSidesOfTheScale) {
  for (LossType type : kAllTypes) {
    for (double b : kScales) {
      const RobustKernel k = Kernel(type, b);
      for (double rel : kRelativeS) {
        const double s = rel * b * b;
        // h / s = 1e-5 keeps s +- h on one side of b^2 (0.99 and 1.01 above) and the
        // truncation (h/s)^2 ~ 1e-10 relative; round-off is ~eps |rho| / h.
        const double h = 1e-5 * s;
        double rho[3], plus[3], minus[3];
        k.Evaluate(s, rho);
        k.Evaluate(s + h, plus);
        k.Evaluate(s - h, minus);
        const double d1 = (plus[0] - minus[0]) / (2.0 * h);
        const double d2 = (plus[1] - minus[1]) / (2.0 * h);
        EXPECT_NEAR(rho[1], d1, 1e-8 * std::abs(rho[1]) + 1e-15 * std::abs(rho[0]) / h) << Name(k) << " s " << s;
        EXPECT_NEAR(rho[2], d2, 1e-7 * std::abs(rho[2]) + 1e-15 * std::abs(rho[1]) / h) << Name(k) << " s " << s;
        // Robust kernels never grow faster than the square, and are concave.
        EXPECT_GT(rho[1], 0.0);
        EXPECT_LE(rho[1], 1.0);
        EXPECT_LE(rho[2], 0.0);
      }
    }
  }
}

TEST(RobustKernelTest, HuberIsContinuouslyDifferentiableAtTheScale) {
  for (double b : kScales) {
    const RobustKernel k = Kernel(LossType::kHuber, b);
    double below[3], above[3];
    k.Evaluate(b * b * (1.0 - 1e-12), below);
    k.Evaluate(b * b * (1.0 + 1e-12), above);
    EXPECT_NEAR(below[0], above[0], 1e-10 * b * b);
    EXPECT_NEAR(below[1], above[1], 1e-10);
    EXPECT_EQ(below[2], 0.0);
    EXPECT_NEAR(above[2], -0.5 / (b * b), 1e-10 / (b * b));  // rho'' jumps from 0 to -1/(2 b^2).
  }
}

// s from 1e-30 to 1e12, with Cauchy's series threshold s / b^2 = 1e-6 straddled.
std::vector<double> WeightTestS(double b) {
  std::vector<double> s = {1e-30, 1e-20, 1e-12, 1e-8, 1e-3, 1.0, 1e3, 1e6, 1e12};
  for (double rel : kRelativeS) s.push_back(rel * b * b);
  for (double rel : {1e-6 * (1.0 - 1e-9), 1e-6, 1e-6 * (1.0 + 1e-9)}) s.push_back(rel * b * b);
  return s;
}

TEST(RobustKernelTest, WeightSquaredTimesSIsRhoForAllS) {
  for (LossType type : kAllTypes) {
    for (double b : kScales) {
      const RobustKernel k = Kernel(type, b);
      double w, dw;
      k.Weight(0.0, &w, &dw);
      EXPECT_EQ(w, 1.0) << Name(k);
      for (double s : WeightTestS(b)) {
        k.Weight(s, &w, &dw);
        ASSERT_TRUE(std::isfinite(w) && std::isfinite(dw)) << Name(k) << " s " << s;
        EXPECT_GT(w, 0.0);
        EXPECT_LE(w, 1.0);
        // A few ulp: w^2 s and rho(s) are both computed without cancellation.
        EXPECT_NEAR(w * w * s, k.Rho(s), 1e-14 * k.Rho(s)) << Name(k) << " s " << s;
      }
    }
  }
}

TEST(RobustKernelTest, WeightDerivativeMatchesCentralDifferences) {
  for (LossType type : kAllTypes) {
    for (double b : kScales) {
      const RobustKernel k = Kernel(type, b);
      for (double s : WeightTestS(b)) {
        // Below s = 1e-4 b^2, w moves by less than ~1e-5 over any usable step:
        // covered by the limit test below instead.
        if (s < 1e-4 * b * b) continue;
        const double h = 1e-4 * s;
        // Huber's w'' jumps at b^2: a difference straddling it is only O(h).
        if (type == LossType::kHuber && std::abs(s - b * b) < 2.0 * h) continue;
        double w, dw, w_plus, w_minus, unused;
        k.Weight(s, &w, &dw);
        k.Weight(s + h, &w_plus, &unused);
        k.Weight(s - h, &w_minus, &unused);
        const double numeric = (w_plus - w_minus) / (2.0 * h);
        EXPECT_NEAR(dw, numeric, 1e-6 * std::abs(dw) + 1e-14 / h) << Name(k) << " s " << s;
      }
    }
  }
}

TEST(RobustKernelTest, WeightDerivativeAtTheOriginIsRhoSecondDerivativeOverFour) {
  // w^2 = rho(s) / s = 1 + rho''(0) s / 2 + O(s^2), so dw/ds -> rho''(0) / 4.
  for (LossType type : kAllTypes) {
    for (double b : kScales) {
      const RobustKernel k = Kernel(type, b);
      double rho0[3];
      k.Evaluate(0.0, rho0);
      for (double rel : {0.0, 1e-30, 1e-16, 1e-12}) {
        double w, dw;
        k.Weight(rel * b * b, &w, &dw);
        EXPECT_NEAR(dw, rho0[2] / 4.0, 1e-9 / (b * b)) << Name(k) << " s/b^2 " << rel;
        EXPECT_NEAR(w, 1.0, 1e-11) << Name(k) << " s/b^2 " << rel;
      }
    }
  }
}

TEST(RobustKernelTest, CauchyWeightIsContinuousAcrossItsSeriesThreshold) {
  for (double b : kScales) {
    const RobustKernel k = Kernel(LossType::kCauchy, b);
    double w_below, dw_below, w_above, dw_above;
    k.Weight(1e-6 * b * b * (1.0 - 1e-12), &w_below, &dw_below);
    k.Weight(1e-6 * b * b * (1.0 + 1e-12), &w_above, &dw_above);
    EXPECT_NEAR(w_below, w_above, 1e-15);
    // The closed form's x/(1+x) - log1p(x) cancels to ~1e-10 relative here.
    EXPECT_NEAR(dw_below, dw_above, 1e-9 * std::abs(dw_below));
  }
}

TEST(RobustKernelTest, RobustifiedResidualSquaredNormIsTheRobustCost) {
  std::mt19937 rng(1);
  std::normal_distribution<double> normal(0.0, 1.0);
  for (LossType type : kAllTypes) {
    for (double b : kScales) {
      for (KernelMode mode : {KernelMode::kPerBlock, KernelMode::kPerComponent}) {
        const RobustKernel k = Kernel(type, b, mode);
        for (int k_dim : {1, 2, 3, 6}) {
          for (double magnitude : {0.0, 1e-9, 0.1, 1.0, 10.0, 1e4}) {
            std::vector<double> r(k_dim);
            for (double& x : r) x = magnitude * b * normal(rng);
            double expected = 0.0;
            if (mode == KernelMode::kPerBlock) {
              double s = 0.0;
              for (double x : r) s += x * x;
              expected = k.Rho(s);
            } else {
              for (double x : r) expected += k.Rho(x * x);
            }
            std::vector<double> rescaled = r;
            k.Robustify(k_dim, rescaled.data(), 0, nullptr, nullptr);
            double norm2 = 0.0;
            for (double x : rescaled) norm2 += x * x;
            EXPECT_NEAR(norm2, expected, 1e-14 * expected) << Name(k) << " |r| ~ " << magnitude * b;
            EXPECT_NEAR(k.ObjectiveOf(k_dim, r.data()), expected, 1e-14 * expected) << Name(k);
          }
        }
      }
    }
  }
}

// Robustify alone, on an affine residual r(x) = r0 + A x: the rescaled
// Jacobian against central differences of the rescaled residual.
TEST(RobustKernelTest, RobustifiedJacobianOfAnAffineResidual) {
  using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  std::mt19937 rng(2);
  std::normal_distribution<double> normal(0.0, 1.0);
  for (LossType type : kAllTypes) {
    for (KernelMode mode : {KernelMode::kPerBlock, KernelMode::kPerComponent}) {
      const RobustKernel k = Kernel(type, 2.0, mode);
      for (double magnitude : {0.0, 0.3, 1.5, 30.0}) {
        const int dim = 3;
        const int cols[2] = {4, 2};
        Eigen::VectorXd r0(dim);
        for (int i = 0; i < dim; ++i) r0[i] = magnitude * normal(rng);
        RowMatrix A0 = RowMatrix::NullaryExpr(dim, cols[0], [&] { return normal(rng); });
        RowMatrix A1 = RowMatrix::NullaryExpr(dim, cols[1], [&] { return normal(rng); });
        auto rescaled = [&](const Eigen::VectorXd& x0, const Eigen::VectorXd& x1) {
          Eigen::VectorXd r = r0 + A0 * x0 + A1 * x1;
          k.Robustify(dim, r.data(), 0, nullptr, nullptr);
          return r;
        };
        Eigen::VectorXd r = r0;
        RowMatrix J0 = A0, J1 = A1;
        double* jacobians[3] = {J0.data(), nullptr, J1.data()};  // A null entry is skipped.
        const int all_cols[3] = {cols[0], 7, cols[1]};
        k.Robustify(dim, r.data(), 3, jacobians, all_cols);
        EXPECT_TRUE(testing::MatricesNear(
            r, rescaled(Eigen::VectorXd::Zero(4), Eigen::VectorXd::Zero(2)), 1e-15, 0.0, "residual"));
        const double h = 1e-6;
        Eigen::MatrixXd N0(dim, cols[0]), N1(dim, cols[1]);
        for (int c = 0; c < cols[0]; ++c) {
          const Eigen::VectorXd e = h * Eigen::VectorXd::Unit(cols[0], c);
          N0.col(c) = (rescaled(e, Eigen::VectorXd::Zero(2)) - rescaled(-e, Eigen::VectorXd::Zero(2))) / (2.0 * h);
        }
        for (int c = 0; c < cols[1]; ++c) {
          const Eigen::VectorXd e = h * Eigen::VectorXd::Unit(cols[1], c);
          N1.col(c) = (rescaled(Eigen::VectorXd::Zero(4), e) - rescaled(Eigen::VectorXd::Zero(4), -e)) / (2.0 * h);
        }
        EXPECT_TRUE(testing::MatricesNear(J0, N0, 1e-6, 1e-8, Name(k) + " block 0")) << "|r0| " << r0.norm();
        EXPECT_TRUE(testing::MatricesNear(J1, N1, 1e-6, 1e-8, Name(k) + " block 2")) << "|r0| " << r0.norm();
      }
    }
  }
}

TEST(RobustKernelTest, NoneLeavesResidualAndJacobianUntouched) {
  for (KernelMode mode : {KernelMode::kPerBlock, KernelMode::kPerComponent}) {
    const RobustKernel k = Kernel(LossType::kNone, 1.0, mode);
    double r[2] = {3.0, -4.0};
    double J[6] = {1, 2, 3, 4, 5, 6};
    double* jacobians[1] = {J};
    const int cols[1] = {3};
    k.Robustify(2, r, 1, jacobians, cols);
    EXPECT_EQ(r[0], 3.0);
    EXPECT_EQ(r[1], -4.0);
    for (int i = 0; i < 6; ++i) EXPECT_EQ(J[i], i + 1.0);
    EXPECT_EQ(k.ObjectiveOf(2, r), 25.0);
  }
}

// A BAL reprojection factor in a Problem, its observation `offset_px` away from
// the projection (0: exactly on it, the |r| -> 0 limit).
Problem MakeBalProblem(const RobustKernel& kernel, const Eigen::Vector2d& offset_px, double sigma_px) {
  BalCamera camera;
  camera << 0.4, -0.3, 0.2, 0.3, -0.1, -2.0, 600.0, -0.12, 0.02;
  const Eigen::Vector3d X(0.5, -0.4, -3.0);
  Eigen::Vector2d u;
  EXPECT_TRUE(ProjectBal(camera.data(), X.data(), u.data(), nullptr, nullptr));
  Problem problem;
  const int c = problem.AddVariable(Manifold::kBalCamera, VariableRole::kCamera, camera.data(), kBalCameraDim);
  const int p = problem.AddVariable(Manifold::kEuclidean, VariableRole::kPoint, X.data(), kPointDim);
  problem.AddFactor(std::make_unique<BalReprojectionFactor>(c, p, u + offset_px, sigma_px), kernel);
  return problem;
}

TEST(RobustKernelTest, RobustifiedJacobiansThroughProblemPassTheNumericCheck) {
  for (LossType type : kAllTypes) {
    for (double b : {1.0, 10.0}) {
      for (KernelMode mode : {KernelMode::kPerBlock, KernelMode::kPerComponent}) {
        const RobustKernel k = Kernel(type, b, mode);
        // Whitened residuals from 0 (observation == projection) through the
        // scale to 30 b, with components on either side of b per component.
        for (const Eigen::Vector2d& offset : {Eigen::Vector2d(0.0, 0.0),
                                              Eigen::Vector2d(1e-9, -2e-9),
                                              Eigen::Vector2d(0.3, -0.2),
                                              Eigen::Vector2d(0.2 * b, 3.0 * b),
                                              Eigen::Vector2d(-1.7 * b, 0.9 * b),
                                              Eigen::Vector2d(25.0 * b, -18.0 * b)}) {
          for (double sigma : {1.0, 2.0}) {
            const Problem problem = MakeBalProblem(k, offset, sigma);
            EXPECT_TRUE(testing::JacobiansNear(problem, 0, 1e-6, 1e-6))
                << Name(k) << " offset " << offset.transpose() << " sigma " << sigma;
          }
        }
      }
    }
  }
}

TEST(RobustKernelTest, ResidualExactlyZeroKeepsTheRawJacobian) {
  // At r = 0, w = 1 and the chain-rule term vanishes: the robustified
  // Jacobian is the raw one, for every kernel and mode.
  for (LossType type : kAllTypes) {
    for (KernelMode mode : {KernelMode::kPerBlock, KernelMode::kPerComponent}) {
      const Problem problem = MakeBalProblem(Kernel(type, 2.0, mode), Eigen::Vector2d::Zero(), 1.0);
      double r[2], J_cam[18], J_point[6];
      double* jacobians[2] = {J_cam, J_point};
      ASSERT_TRUE(problem.Linearize(0, r, jacobians));
      EXPECT_EQ(r[0], 0.0);
      EXPECT_EQ(r[1], 0.0);
      double raw_r[2], raw_cam[18], raw_point[6];
      double* raw_jacobians[2] = {raw_cam, raw_point};
      const double* values[2] = {problem.values(0), problem.values(1)};
      ASSERT_TRUE(problem.factor(0).Evaluate(values, raw_r, raw_jacobians));
      for (int i = 0; i < 18; ++i) EXPECT_EQ(J_cam[i], raw_cam[i]);
      for (int i = 0; i < 6; ++i) EXPECT_EQ(J_point[i], raw_point[i]);
    }
  }
}

TEST(RobustKernelTest, ValidateRejectsNonPositiveOrNonFiniteScale) {
  EXPECT_TRUE(RobustKernel().Validate().ok());
  for (LossType type : {LossType::kHuber, LossType::kPseudoHuber, LossType::kCauchy}) {
    EXPECT_TRUE(Kernel(type, 1.0).Validate().ok());
    EXPECT_TRUE(Kernel(type, 1e-6).Validate().ok());
    for (double bad : {0.0,
                       -0.0,
                       -1.0,
                       std::numeric_limits<double>::quiet_NaN(),
                       std::numeric_limits<double>::infinity(),
                       -std::numeric_limits<double>::infinity()}) {
      const Status status = Kernel(type, bad).Validate();
      EXPECT_FALSE(status.ok()) << LossTypeName(type) << " scale " << bad;
      EXPECT_EQ(status.code(), Status::Code::kInvalidArgument);
      EXPECT_NE(status.message().find("RobustKernel::scale"), std::string::npos) << status.message();
    }
  }
}

TEST(RobustKernelTest, LossTypeNamesRoundTrip) {
  EXPECT_STREQ(LossTypeName(LossType::kNone), "none");
  EXPECT_STREQ(LossTypeName(LossType::kHuber), "huber");
  EXPECT_STREQ(LossTypeName(LossType::kPseudoHuber), "pseudo-huber");
  EXPECT_STREQ(LossTypeName(LossType::kCauchy), "cauchy");
  for (LossType type : kAllTypes) {
    const Result<LossType> parsed = ParseLossType(LossTypeName(type));
    ASSERT_TRUE(parsed.ok()) << LossTypeName(type);
    EXPECT_EQ(*parsed, type);
  }
}

TEST(RobustKernelTest, ParseLossTypeRejectsUnknownNames) {
  for (const char* bad :
       {"", "Huber", "HUBER", "pseudo_huber", "pseudohuber", "softlone", " huber", "huber ", "cauchy2", "l2"}) {
    const Result<LossType> parsed = ParseLossType(bad);
    EXPECT_FALSE(parsed.ok()) << "'" << bad << "'";
    EXPECT_EQ(parsed.status().code(), Status::Code::kInvalidArgument);
    EXPECT_NE(parsed.status().message().find(std::string("'") + bad + "'"), std::string::npos)
        << parsed.status().message();
  }
}

}  // namespace
}  // namespace rise
