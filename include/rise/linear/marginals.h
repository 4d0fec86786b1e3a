// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_LINEAR_MARGINALS_H_
#define RISE_LINEAR_MARGINALS_H_

#include <utility>
#include <vector>

#include <Eigen/Core>
#include <Eigen/SparseCore>

#include "rise/core/status.h"

namespace rise {

// The entries of (L L^T)^-1 on the pattern of a sparse Cholesky factor L
// (Takahashi's recurrence; Kaess and Dellaert's covariance recovery from R =
// L^T). The pattern of L is closed under the recurrence, so every marginal
// block of a variable, and every block between variables that share a
// factor, comes out without forming the dense inverse.
// L: lower triangular, column-major, row indices sorted, diagonal first and
// nonzero. Returns the lower triangle of the inverse with L's pattern, or
// InvalidArgument when L breaks those rules or its pattern is not closed
// (a factor whose structural zeros were dropped).
Result<Eigen::SparseMatrix<double>> InverseOnFactorPattern(const Eigen::SparseMatrix<double>& L);

// The diagonal blocks (first column, size) of (L L^T)^-1 for a factor in its
// own column order, e.g. the incremental solver's R = L^T.
Result<std::vector<Eigen::MatrixXd>> MarginalBlocksOfFactor(const Eigen::SparseMatrix<double>& L,
                                                            const std::vector<std::pair<int, int>>& blocks);

// The diagonal blocks of A^-1 for a symmetric positive definite A: CHOLMOD
// factors A with an AMD ordering, then InverseOnFactorPattern.
struct MarginalBlocksOptions {
  // A pivot L_kk^2 below this fraction of A_kk is rank deficiency (a free
  // gauge or an unobserved variable), not information: an error, as Ceres's
  // min_reciprocal_condition_number makes it one.
  double min_pivot_ratio = 1e-14;
};
struct MarginalBlocks {
  std::vector<Eigen::MatrixXd> blocks;  // one per requested block, in request order.
  long long factor_nonzeros = 0;        // of L, for cost reports.
};
// a_upper: the upper triangle of A (column-major; entries below the diagonal
// are ignored). block_start: first column of each block, plus A's size at the
// end. Failure (not positive definite, rank deficient) is Numerical, and
// *failed_column (when given) names A's column where it showed.
Result<MarginalBlocks> ComputeMarginalBlocks(const Eigen::SparseMatrix<double>& a_upper,
                                             const std::vector<int>& block_start,
                                             const std::vector<int>& wanted,
                                             const MarginalBlocksOptions& options = MarginalBlocksOptions(),
                                             int* failed_column = nullptr);

}  // namespace rise

#endif  // RISE_LINEAR_MARGINALS_H_
