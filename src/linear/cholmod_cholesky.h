// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_SRC_LINEAR_CHOLMOD_CHOLESKY_H_
#define RISE_SRC_LINEAR_CHOLMOD_CHOLESKY_H_

#include <memory>
#include <vector>

#include <Eigen/Core>

#include "rise/core/status.h"

namespace rise::internal {

// Supernodal CHOLMOD Cholesky of a symmetric positive definite matrix given by
// its upper triangle in CSC form with a fixed pattern. The symbolic analysis
// (AMD ordering, supernodes) runs once; Factorize refills the values.
class CholmodCholesky {
 public:
  CholmodCholesky(int n, std::vector<int> col_ptr, std::vector<int> row_idx);
  ~CholmodCholesky();
  CholmodCholesky(const CholmodCholesky&) = delete;
  CholmodCholesky& operator=(const CholmodCholesky&) = delete;

  // values in the order of row_idx. On failure (not positive definite) the
  // message names the scalar column (original order) where it broke down;
  // *failed_column receives it (or -1). A system CHOLMOD could not analyze
  // (too large for 32-bit indices, or no memory) fails every call.
  Status Factorize(const std::vector<double>& values, int* failed_column);
  // x = A^-1 b with the last successful factorization.
  void Solve(const Eigen::VectorXd& b, Eigen::VectorXd* x);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace rise::internal

#endif  // RISE_SRC_LINEAR_CHOLMOD_CHOLESKY_H_
