// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_SRC_LINEAR_INCREMENTAL_SUPPORT_H_
#define RISE_SRC_LINEAR_INCREMENTAL_SUPPORT_H_

#include <vector>

#include <Eigen/SparseCore>

#include "rise/core/status.h"

namespace rise::internal {

// Fill-reducing column ordering of a block Jacobian whose row r touches the
// columns rows[r] (CCOLAMD). group[c] (empty: all 0) constrains the order:
// columns of group 0 come first, then group 1, ... Returns order[k] = the
// column pivoted k-th.
std::vector<int> OrderColumns(int num_cols, const std::vector<std::vector<int>>& rows, const std::vector<int>& group);

// Lower-triangular L with L L^T = A for a symmetric positive definite A given
// by its upper triangle (CSC), in A's own ordering (no permutation: the
// caller has already ordered the columns). Supernodal CHOLMOD. Fails with
// kNumerical naming the column where A is not positive definite.
Status FactorLowerCholesky(const Eigen::SparseMatrix<double>& upper, Eigen::SparseMatrix<double>* L, int* failed_column);

}  // namespace rise::internal

#endif  // RISE_SRC_LINEAR_INCREMENTAL_SUPPORT_H_
