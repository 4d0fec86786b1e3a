// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_SOLVE_COVARIANCE_H_
#define RISE_SOLVE_COVARIANCE_H_

#include <string>
#include <vector>

#include <Eigen/Core>

#include "rise/core/status.h"
#include "rise/model/problem.h"

namespace rise {

// Which of the estimate's unobservable directions the covariance leaves out.
enum class CovarianceGauge {
  // The problem's constant variables fix the gauge (BA: cameras held constant,
  // two of them for the 7-DoF similarity; pose graphs: pose 0). A singular
  // information matrix is an error that names the variable where it showed.
  kConstantVariables,
  // Moore-Penrose pseudo-inverse of the whole information matrix (Ceres's
  // DENSE_SVD): the minimum-norm gauge, dense, so for small problems only.
  kMinimumNorm,
};

struct CovarianceOptions {
  CovarianceGauge gauge = CovarianceGauge::kConstantVariables;
  // kConstantVariables: a Cholesky pivot^2 below this fraction of its
  // diagonal entry is rank deficiency. kMinimumNorm: eigenvalues below this
  // fraction of the largest are the null space (Ceres's
  // min_reciprocal_condition_number, the same default).
  double min_reciprocal_condition = 1e-14;
  // kMinimumNorm: refuse problems with more free parameters than this (the
  // eigendecomposition is cubic in them).
  int max_dense_parameters = 6000;
  int num_threads = 1;
};

// Marginal covariances at the problem's current estimate: the diagonal blocks
// of (J^T J)^-1, J the whitened Jacobian of every factor with its kernel
// applied as sqrt(rho') (Ceres's Covariance with a concave loss does the
// same), so cost = S / 2 has Hessian J^T J. Each block lives in the tangent
// of its variable's update rule (Problem::Plus), Ceres's
// GetCovarianceBlockInTangentSpace.
struct Covariance {
  std::string gauge;                    // "constant variables" | "minimum norm".
  // "estimate": a factorization of J^T J at the current estimate;
  // "incremental factor": the online solver's R (IncrementalSolver::ComputeCovariance).
  std::string source = "estimate";
  std::vector<int> variables;           // as requested.
  std::vector<Eigen::MatrixXd> blocks;  // dim x dim, one per entry of `variables`.
  int num_parameters = 0;               // free tangent dimensions in the information matrix.
  long long factor_nonzeros = 0;        // kConstantVariables: nonzeros of the Cholesky factor.
  double time_s = 0.0;
};

// variables: free variables with at least one factor (empty: every such
// variable, in id order). A constant variable, or one no factor touches, is
// InvalidArgument; an undefined residual or a singular information matrix is
// Numerical, with the variable named and how to fix the gauge.
Result<Covariance> ComputeCovariance(const Problem& problem,
                                     const std::vector<int>& variables,
                                     const CovarianceOptions& options = CovarianceOptions());

// The variables ComputeCovariance covers by default (free, with a factor).
std::vector<int> CovarianceVariables(const Problem& problem);

}  // namespace rise

#endif  // RISE_SOLVE_COVARIANCE_H_
