// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_LINEAR_SPARSE_CHOLESKY_H_
#define RISE_LINEAR_SPARSE_CHOLESKY_H_

#include <vector>

#include <Eigen/SparseCore>

#include "rise/core/status.h"

namespace rise {

// The sparse Cholesky pieces the incremental solver and the marginal
// covariances build on.

// Fill-reducing column ordering of a block Jacobian whose row r touches the
// columns rows[r] (CCOLAMD). group[c] (empty: all 0) constrains the order:
// columns of group 0 come first, then group 1, ... Returns order[k] = the
// column pivoted k-th.
std::vector<int> OrderColumns(int num_cols, const std::vector<std::vector<int>>& rows, const std::vector<int>& group);

// Lower-triangular L with L L^T = A for a symmetric positive definite A given
// by its upper triangle (CSC), in A's own ordering (no permutation: the
// caller has already ordered the columns; the incremental solver's R = L^T).
// CHOLMOD; L keeps the factor's symbolic pattern, structural zeros included.
// Fails with kNumerical naming A's column where it is not positive definite.
Status FactorLowerCholesky(const Eigen::SparseMatrix<double>& upper, Eigen::SparseMatrix<double>* L, int* failed_column);
// The same with CHOLMOD's AMD ordering: L L^T = P A P^T, where order[k] is
// A's column pivoted k-th. Supernodal (always L L^T), so an indefinite A
// fails at its pivot rather than carrying a negative D.
Status FactorLowerCholeskyOrdered(const Eigen::SparseMatrix<double>& upper, Eigen::SparseMatrix<double>* L,
                                  std::vector<int>* order, int* failed_column);

}  // namespace rise

#endif  // RISE_LINEAR_SPARSE_CHOLESKY_H_
