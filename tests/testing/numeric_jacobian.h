// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_TESTS_TESTING_NUMERIC_JACOBIAN_H_
#define RISE_TESTS_TESTING_NUMERIC_JACOBIAN_H_

#include <string>

#include <Eigen/Core>
#include <gtest/gtest.h>

#include "rise/model/problem.h"

namespace rise::testing {

// Default absolute floor of EXPECT_JACOBIANS_NEAR: central differences with
// step h carry a round-off error of about eps |r| / h (1e-8 for |r| ~ 100 and
// h = 1e-6), so entries that are exactly zero analytically need a floor.
constexpr double kDefaultJacobianAbsTol = 1e-6;

// Entry-wise comparison: |analytic - numeric| <= abs_tol + rel_tol * max(|analytic|, |numeric|)
// for every entry (and equal shapes, finite entries). On failure the message
// names `what`, the worst entry and prints both matrices.
::testing::AssertionResult MatricesNear(const Eigen::MatrixXd& analytic,
                                        const Eigen::MatrixXd& numeric,
                                        double rel_tol,
                                        double abs_tol,
                                        const std::string& what = "Jacobian");

// Central-difference Jacobian of factor `factor` with respect to the tangent of
// its j-th variable: column k is (r(x [+] h e_k) - r(x [+] -h e_k)) / (2 h), the
// variable moved through Problem::Plus (the solver's update rule) and every
// other variable held at problem.parameters(). `robustified` selects the
// residual of Problem::Linearize (whitened, then robustified by the factor's
// kernel) or the raw Factor::Evaluate residual. Returns an empty matrix when
// the residual is undefined at either side.
Eigen::MatrixXd NumericJacobian(const Problem& problem, int factor, int j, double step, bool robustified);

// The analytic Jacobian blocks of factor `factor` against central differences
// through Problem::Plus, twice: the robustified residual of Problem::Linearize
// (blocks of constant variables must be left unwritten, and are not compared)
// and the raw residual of Factor::Evaluate (every block). Also checks that the
// residual returned with Jacobians equals the one returned without. Entries
// are compared as in MatricesNear. A variable appearing twice in one factor is
// not supported (its blocks would have to be summed).
::testing::AssertionResult JacobiansNear(
    const Problem& problem, int factor, double step, double rel_tol, double abs_tol = kDefaultJacobianAbsTol);

}  // namespace rise::testing

// EXPECT_JACOBIANS_NEAR(problem, factor, /*step=*/1e-6, /*rel_tol=*/1e-6): the
// analytic Jacobians of `factor` (robustified and raw) match central
// differences through Problem::Plus, with the default absolute floor.
#define EXPECT_JACOBIANS_NEAR(problem, factor, step, rel_tol) \
  EXPECT_TRUE(::rise::testing::JacobiansNear((problem), (factor), (step), (rel_tol)))
#define ASSERT_JACOBIANS_NEAR(problem, factor, step, rel_tol) \
  ASSERT_TRUE(::rise::testing::JacobiansNear((problem), (factor), (step), (rel_tol)))

#endif  // RISE_TESTS_TESTING_NUMERIC_JACOBIAN_H_
