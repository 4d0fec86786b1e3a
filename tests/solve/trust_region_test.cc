// SPDX-License-Identifier: BSD-3-Clause
// The trust-region building blocks against the paper: Algorithm 1
// (ComputeDogLegStep: GN inside the region, scaled SD outside, the blend on
// the boundary, including nearly collinear and opposite h_sd / h_gn, tiny
// radii, h_sd = 0 and huge h_gn), Algorithm 2 (UpdateTrustRadius, including
// the boundary values 0.75 and 0.25), the gain ratio of eq. (23) for every
// input class, and the steepest-descent scale of eq. (25).
#include "rise/solve/trust_region.h"

#include <algorithm>
#include <cmath>
#include <initializer_list>
#include <limits>
#include <random>
#include <string>

#include <Eigen/Core>
#include <gtest/gtest.h>

namespace rise {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

Eigen::VectorXd RandomVector(int n, std::mt19937* rng) {
  std::normal_distribution<double> normal(0.0, 1.0);
  Eigen::VectorXd v(n);
  for (int i = 0; i < n; ++i) v[i] = normal(*rng);
  return v;
}

Eigen::VectorXd Vec(std::initializer_list<double> values) {
  Eigen::VectorXd v(static_cast<int>(values.size()));
  int i = 0;
  for (double x : values) v[i++] = x;
  return v;
}

// The boundary root of |h_sd + beta (h_gn - h_sd)| = delta in long double,
// written out independently of the implementation (plain quadratic formula,
// positive root; long double makes its cancellation harmless at these scales).
long double ReferenceBeta(const Eigen::VectorXd& h_gn, const Eigen::VectorXd& h_sd, double delta) {
  long double a = 0, b = 0, c = 0;
  for (int i = 0; i < h_gn.size(); ++i) {
    const long double sd = h_sd[i], diff = static_cast<long double>(h_gn[i]) - sd;
    a += diff * diff;
    b += 2 * sd * diff;
    c += sd * sd;
  }
  c -= static_cast<long double>(delta) * delta;
  return (-b + std::sqrt(b * b - 4 * a * c)) / (2 * a);
}

// Checks a blend step: on the boundary to 1e-12 relative, beta in [0, 1],
// h = h_sd + beta (h_gn - h_sd), and beta the boundary root.
void ExpectBlend(const Eigen::VectorXd& h_gn, const Eigen::VectorXd& h_sd, double delta) {
  ASSERT_LT(h_sd.norm(), delta);
  ASSERT_GT(h_gn.norm(), delta);
  const DogLegStep step = ComputeDogLegStep(h_gn, h_sd, delta);
  EXPECT_EQ(step.kind, StepKind::kBlend) << StepKindName(step.kind);
  ASSERT_TRUE(step.h.allFinite());
  EXPECT_GE(step.beta, 0.0);
  EXPECT_LE(step.beta, 1.0);
  EXPECT_NEAR(step.h.norm(), delta, 1e-12 * delta) << "beta " << step.beta;
  const Eigen::VectorXd on_segment = h_sd + step.beta * (h_gn - h_sd);
  EXPECT_LE((step.h - on_segment).norm(), 1e-12 * delta);
  // beta against the reference, to the accuracy the boundary condition fixes
  // it: a norm error of 1e-12 delta moves beta by 1e-12 delta / (d|h|/dbeta).
  const long double beta_ref = ReferenceBeta(h_gn, h_sd, delta);
  long double slope = 0;
  for (int i = 0; i < h_gn.size(); ++i) {
    const long double diff = static_cast<long double>(h_gn[i]) - h_sd[i];
    slope += (h_sd[i] + beta_ref * diff) * diff;
  }
  slope = std::abs(slope) / delta;
  const double beta_tol = std::max(1e-15, static_cast<double>(1e-12L * delta / slope));
  EXPECT_NEAR(step.beta, static_cast<double>(beta_ref), beta_tol);
}

// ---------------------------------------------------------------- Algorithm 1

TEST(ComputeDogLegStepTest, GaussNewtonInsideRegionIsReturnedExactly) {
  std::mt19937 rng(1);
  for (int trial = 0; trial < 50; ++trial) {
    const Eigen::VectorXd h_gn = RandomVector(7, &rng);
    const Eigen::VectorXd h_sd = RandomVector(7, &rng);
    const double delta = h_gn.norm() * (1.0 + trial);
    const DogLegStep step = ComputeDogLegStep(h_gn, h_sd, delta);
    EXPECT_EQ(step.kind, StepKind::kGaussNewton);
    EXPECT_TRUE(step.h == h_gn);  // Bitwise: line 3 copies h_gn.
  }
}

TEST(ComputeDogLegStepTest, GaussNewtonOnTheBoundaryIsInside) {
  // |h_gn| = 5 exactly: line 2 uses <=.
  const Eigen::VectorXd h_gn = Vec({3.0, 4.0});
  const DogLegStep step = ComputeDogLegStep(h_gn, Vec({0.1, 0.0}), 5.0);
  EXPECT_EQ(step.kind, StepKind::kGaussNewton);
  EXPECT_TRUE(step.h == h_gn);
  // A zero GN step (at a stationary point) is always inside.
  const DogLegStep zero = ComputeDogLegStep(Eigen::VectorXd::Zero(3), Eigen::VectorXd::Zero(3), 1.0);
  EXPECT_EQ(zero.kind, StepKind::kGaussNewton);
  EXPECT_TRUE(zero.h.isZero(0.0));
}

TEST(ComputeDogLegStepTest, SteepestDescentOutsideIsScaledToTheBoundary) {
  std::mt19937 rng(2);
  for (int trial = 0; trial < 50; ++trial) {
    const Eigen::VectorXd h_sd = RandomVector(6, &rng);
    const Eigen::VectorXd h_gn = 3.0 * RandomVector(6, &rng).normalized() * h_sd.norm();
    const double delta = h_sd.norm() * (0.01 + 0.98 * trial / 50.0);
    const DogLegStep step = ComputeDogLegStep(h_gn, h_sd, delta);
    EXPECT_EQ(step.kind, StepKind::kSteepestDescent);
    const Eigen::VectorXd want = (delta / h_sd.norm()) * h_sd;
    EXPECT_LE((step.h - want).norm(), 1e-15 * delta);
    EXPECT_NEAR(step.h.norm(), delta, 1e-14 * delta);
  }
  // |h_sd| = delta exactly: line 4 uses >=, the step is h_sd itself.
  const Eigen::VectorXd h_sd = Vec({0.0, 3.0, 4.0});
  const DogLegStep step = ComputeDogLegStep(Vec({0.0, 30.0, 40.0}), h_sd, 5.0);
  EXPECT_EQ(step.kind, StepKind::kSteepestDescent);
  EXPECT_TRUE(step.h == h_sd);
}

TEST(ComputeDogLegStepTest, BlendHitsTheBoundaryForRandomSteps) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  for (int trial = 0; trial < 200; ++trial) {
    SCOPED_TRACE(trial);
    const Eigen::VectorXd h_gn = RandomVector(9, &rng) * std::pow(10.0, 4.0 * unit(rng) - 2.0);
    const Eigen::VectorXd h_sd = RandomVector(9, &rng).normalized() * h_gn.norm() * (0.01 + 0.9 * unit(rng));
    const double lo = h_sd.norm(), hi = h_gn.norm();
    const double delta = lo + (hi - lo) * (0.001 + 0.998 * unit(rng));
    ExpectBlend(h_gn, h_sd, delta);
  }
}

TEST(ComputeDogLegStepTest, BlendNearlyCollinearSteps) {
  // h_gn almost parallel to h_sd: c = h_sd.(h_gn - h_sd) > 0 and B small
  // relative to c^2 (the form where a naive root cancels).
  const Eigen::VectorXd h_sd = Vec({1.0, 2.0, -0.5});
  for (double eps : {1e-3, 1e-8, 1e-12, 0.0}) {
    SCOPED_TRACE(eps);
    const Eigen::VectorXd h_gn = 4.0 * h_sd + eps * Vec({0.3, -0.1, 0.7});
    for (double t : {1.000001, 1.5, 3.9999}) ExpectBlend(h_gn, h_sd, t * h_sd.norm());
  }
  // Barely longer than h_sd: delta just inside (|h_sd|, |h_gn|).
  const Eigen::VectorXd h_gn = (1.0 + 1e-9) * h_sd;
  ExpectBlend(h_gn, h_sd, (1.0 + 0.5e-9) * h_sd.norm());
}

TEST(ComputeDogLegStepTest, BlendOppositeDirections) {
  // h_gn = -k h_sd: the segment passes through 0, c < 0.
  const Eigen::VectorXd h_sd = Vec({0.6, -0.8});
  for (double k : {1.5, 10.0, 1e6}) {
    SCOPED_TRACE(k);
    const Eigen::VectorXd h_gn = -k * h_sd;
    for (double delta : {1.0 + 1e-9, 1.2, 0.999 * k}) ExpectBlend(h_gn, h_sd, delta);
  }
  // Nearly opposite, not exactly.
  ExpectBlend(Vec({-10.0, 0.001}), Vec({1.0, 0.0}), 5.0);
  // Orthogonal.
  ExpectBlend(Vec({0.0, 10.0}), Vec({1.0, 0.0}), 5.0);
}

TEST(ComputeDogLegStepTest, BlendTinyRadius) {
  std::mt19937 rng(4);
  // The trust radius can legitimately reach DogLegOptions::min_radius = 1e-32.
  for (double scale : {1e-8, 1e-20, 1e-32, 1e-60}) {
    SCOPED_TRACE(scale);
    const Eigen::VectorXd h_sd = RandomVector(5, &rng) * scale;
    const Eigen::VectorXd h_gn = RandomVector(5, &rng).normalized() * (4.0 * h_sd.norm());
    ExpectBlend(h_gn, h_sd, 2.0 * h_sd.norm());
  }
  // Tiny h_sd and delta against an O(1) h_gn.
  const Eigen::VectorXd h_sd = Vec({1e-12, -2e-12, 0.0});
  ExpectBlend(Vec({1.0, 1.0, 1.0}), h_sd, 1e-11);
}

TEST(ComputeDogLegStepTest, BlendWithZeroSteepestDescentStep) {
  // h_sd = 0 (g = 0 or J g = 0, SteepestDescentScale returns 0): Algorithm 1
  // reaches line 7 (|h_sd| = 0 < delta), whose step is beta h_gn with
  // beta = delta / |h_gn|: the GN direction cut to the boundary, finite.
  const Eigen::VectorXd h_gn = Vec({3.0, -4.0, 12.0});  // |h_gn| = 13.
  const Eigen::VectorXd h_sd = Eigen::VectorXd::Zero(3);
  const double delta = 2.6;
  const DogLegStep step = ComputeDogLegStep(h_gn, h_sd, delta);
  ASSERT_TRUE(step.h.allFinite());
  EXPECT_NEAR(step.h.norm(), delta, 1e-12 * delta);
  EXPECT_LE((step.h - 0.2 * h_gn).norm(), 1e-15 * delta);
  // The reported kind and beta must describe that step: line 7 (kBlend), and
  // h = h_sd + beta (h_gn - h_sd) with beta = delta / |h_gn| = 0.2 (the
  // header: beta is the root of |h_sd + beta (h_gn - h_sd)| = delta). Known
  // failure at the time of writing: the sd_norm == 0 branch reports kind
  // kGaussNewton and beta 0, which contradicts the step it returns.
  EXPECT_EQ(step.kind, StepKind::kBlend) << StepKindName(step.kind);
  EXPECT_NEAR(step.beta, 0.2, 1e-15) << "h = h_sd + beta (h_gn - h_sd) does not hold for the reported beta";
}

TEST(ComputeDogLegStepTest, BlendWithHugeGaussNewtonStep) {
  // A nearly singular system gives an enormous GN step; the blend must still
  // land on the boundary (no overflow of |h_gn|^2 into inf / NaN).
  const Eigen::VectorXd h_sd = Vec({0.5, 0.25, -0.1});
  for (double scale : {1e8, 1e30, 1e100, 1e150}) {
    SCOPED_TRACE(scale);
    const Eigen::VectorXd h_gn = scale * Vec({0.2, -0.9, 0.4});
    ExpectBlend(h_gn, h_sd, 1.0);
  }
}

TEST(ComputeDogLegStepTest, BlendWithGaussNewtonStepBeyondSquaredRange) {
  // |h_gn| > ~1e154: |h_gn - h_sd|^2 overflows in a naive evaluation. The
  // boundary point is still perfectly representable (beta ~ 1 / |h_gn|), so
  // the step must still have |h| = delta.
  const Eigen::VectorXd h_sd = Vec({0.5, 0.25, -0.1});
  for (double scale : {1e200, 1e300}) {
    SCOPED_TRACE(scale);
    ExpectBlend(scale * Vec({0.2, -0.9, 0.4}), h_sd, 1.0);
  }
}

// ---------------------------------------------------------------- Algorithm 2

TEST(UpdateTrustRadiusTest, Branches) {
  // rho > 0.75: max(delta, 3 |h|).
  EXPECT_EQ(UpdateTrustRadius(0.9, 2.0, 1.0), 6.0);
  EXPECT_EQ(UpdateTrustRadius(0.9, 0.1, 1.0), 1.0);
  EXPECT_EQ(UpdateTrustRadius(1e10, 1.0, 2.0), 3.0);
  EXPECT_EQ(UpdateTrustRadius(std::nextafter(0.75, 1.0), 1.0, 1.0), 3.0);
  // rho < 0.25: delta / 2, for any step norm.
  EXPECT_EQ(UpdateTrustRadius(0.1, 5.0, 1.0), 0.5);
  EXPECT_EQ(UpdateTrustRadius(-1.0, 0.0, 8.0), 4.0);
  EXPECT_EQ(UpdateTrustRadius(-kInf, 1.0, 8.0), 4.0);
  EXPECT_EQ(UpdateTrustRadius(std::nextafter(0.25, 0.0), 1.0, 1.0), 0.5);
  // In between: unchanged.
  EXPECT_EQ(UpdateTrustRadius(0.5, 100.0, 1.0), 1.0);
  EXPECT_EQ(UpdateTrustRadius(0.3, 1e-3, 7.0), 7.0);
  // The boundaries belong to "unchanged": the tests are strict (> 0.75, < 0.25).
  EXPECT_EQ(UpdateTrustRadius(0.75, 100.0, 1.0), 1.0);
  EXPECT_EQ(UpdateTrustRadius(0.25, 100.0, 1.0), 1.0);
}

// After a rejected Gauss-Newton step inside the region: the first halving
// of delta that bites (below the step), as Algorithm 2 would reach it.
TEST(HalveBelowStepTest, LandsOnTheFirstHalvingBelowTheStep) {
  EXPECT_EQ(HalveBelowStep(1e4, 13.0), 1e4 / 1024.0);  // 9.77 < 13 <= 19.5.
  EXPECT_EQ(HalveBelowStep(8.0, 4.0), 2.0);            // delta == |h| still gives h: one more.
  EXPECT_EQ(HalveBelowStep(3.0, 4.0), 3.0);            // already below: unchanged.
  // Nothing to compare with: unchanged (the caller's own rules apply).
  EXPECT_EQ(HalveBelowStep(8.0, 0.0), 8.0);
  EXPECT_EQ(HalveBelowStep(8.0, kInf), 8.0);
  EXPECT_EQ(HalveBelowStep(8.0, std::nan("")), 8.0);
  EXPECT_EQ(HalveBelowStep(kInf, 1.0), kInf);
  // A step near the denormal range still terminates.
  EXPECT_LT(HalveBelowStep(1e300, 1e-300), 1e-300);
}

// --------------------------------------------------------- Gain ratio (23)

TEST(GainRatioTest, NormalRatio) {
  EXPECT_EQ(GainRatio(3.0, 4.0), 0.75);
  EXPECT_EQ(GainRatio(1.0, 1.0), 1.0);
  EXPECT_EQ(GainRatio(-2.0, 4.0), -0.5);
  EXPECT_EQ(GainRatio(0.0, 4.0), 0.0);
  EXPECT_DOUBLE_EQ(GainRatio(1e-20, 3e-20), 1.0 / 3.0);
}

TEST(GainRatioTest, NonFiniteActualReductionRejects) {
  EXPECT_EQ(GainRatio(kNaN, 1.0), -kInf);
  EXPECT_EQ(GainRatio(-kInf, 1.0), -kInf);  // Objective at the proposal is +inf.
  EXPECT_EQ(GainRatio(kInf, 1.0), -kInf);
  EXPECT_EQ(GainRatio(kNaN, 0.0), -kInf);
  EXPECT_EQ(GainRatio(kNaN, -1.0), -kInf);
}

TEST(GainRatioTest, NonPositivePredictedReduction) {
  // The objective still decreased: accept, keep delta (0.5 is in [0.25, 0.75]).
  EXPECT_EQ(GainRatio(1.0, 0.0), 0.5);
  EXPECT_EQ(GainRatio(1.0, -3.0), 0.5);
  EXPECT_EQ(GainRatio(1e-300, -0.0), 0.5);
  // It did not: reject and shrink.
  EXPECT_EQ(GainRatio(0.0, 0.0), -1.0);
  EXPECT_EQ(GainRatio(-1.0, 0.0), -1.0);
  EXPECT_EQ(GainRatio(-1.0, -1.0), -1.0);
  // A NaN prediction is no prediction either.
  EXPECT_EQ(GainRatio(1.0, kNaN), 0.5);
  EXPECT_EQ(GainRatio(-1.0, kNaN), -1.0);
  // Every outcome is finite or -inf, never NaN.
  for (double a : {-kInf, -1.0, 0.0, 1.0, kInf, kNaN}) {
    for (double p : {-kInf, -1.0, 0.0, 1.0, kInf, kNaN}) {
      EXPECT_FALSE(std::isnan(GainRatio(a, p))) << a << " / " << p;
    }
  }
}

// ------------------------------------------------ Steepest-descent scale (25)

TEST(SteepestDescentScaleTest, Cases) {
  EXPECT_EQ(SteepestDescentScale(0.0, 0.0), 0.0);   // g = 0.
  EXPECT_EQ(SteepestDescentScale(0.0, 1.0), 0.0);
  EXPECT_EQ(SteepestDescentScale(4.0, 0.0), 0.0);   // No curvature along g.
  EXPECT_EQ(SteepestDescentScale(4.0, 2.0), 2.0);
}

TEST(SteepestDescentScaleTest, MinimizesTheLinearModelAlongTheGradient) {
  // alpha = argmin_a |r - a J g|^2 with g = J^T r (eq. 25).
  std::mt19937 rng(5);
  Eigen::MatrixXd J(12, 5);
  for (int i = 0; i < J.size(); ++i) J.data()[i] = std::normal_distribution<double>(0.0, 1.0)(rng);
  const Eigen::VectorXd r = RandomVector(12, &rng);
  const Eigen::VectorXd g = J.transpose() * r;
  const double alpha = SteepestDescentScale(g.squaredNorm(), (J * g).squaredNorm());
  ASSERT_GT(alpha, 0.0);
  auto model = [&](double a) { return (r - a * (J * g)).squaredNorm(); };
  EXPECT_LT(model(alpha), model(alpha * (1.0 + 1e-3)));
  EXPECT_LT(model(alpha), model(alpha * (1.0 - 1e-3)));
  // d/da |r - a J g|^2 = -2 g.g + 2 a |J g|^2 = 0 at alpha.
  EXPECT_NEAR(-g.squaredNorm() + alpha * (J * g).squaredNorm(), 0.0, 1e-12 * g.squaredNorm());
}

}  // namespace
}  // namespace rise
