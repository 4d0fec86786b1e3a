// SPDX-License-Identifier: BSD-3-Clause
#include "rise/linear/sparse_cholesky.h"

#include <cstring>
#include <numeric>
#include <string>

#include <ccolamd.h>
#include <cholmod.h>

#include "rise/core/check.h"

namespace rise {

std::vector<int> OrderColumns(int num_cols, const std::vector<std::vector<int>>& rows, const std::vector<int>& group) {
  std::vector<int> order(num_cols);
  std::iota(order.begin(), order.end(), 0);
  if (num_cols <= 1) return order;
  RISE_CHECK(group.empty() || static_cast<int>(group.size()) == num_cols);
  // CCOLAMD wants the pattern by columns: A[p[c] .. p[c+1]) = rows of column c.
  std::vector<int> count(num_cols + 1, 0);
  int nnz = 0;
  for (const auto& row : rows) {
    for (int c : row) {
      RISE_CHECK(c >= 0 && c < num_cols);
      ++count[c + 1];
      ++nnz;
    }
  }
  const int n_row = static_cast<int>(rows.size());
  if (n_row == 0) return order;
  std::vector<int> p(num_cols + 1, 0);
  for (int c = 0; c < num_cols; ++c) p[c + 1] = p[c] + count[c + 1];
  const size_t alen = ccolamd_recommended(nnz, n_row, num_cols);
  RISE_CHECK(alen > 0) << "ccolamd_recommended: problem too large";
  std::vector<int> A(alen);
  std::vector<int> fill(p.begin(), p.end() - 1);
  for (int r = 0; r < n_row; ++r) {
    for (int c : rows[r]) A[fill[c]++] = r;
  }
  double knobs[CCOLAMD_KNOBS];
  ccolamd_set_defaults(knobs);
  int stats[CCOLAMD_STATS];
  std::vector<int> cmember(group.begin(), group.end());
  const int ok = ccolamd(n_row, num_cols, static_cast<int>(alen), A.data(), p.data(), knobs, stats,
                         cmember.empty() ? nullptr : cmember.data());
  RISE_CHECK(ok) << "ccolamd failed with status " << stats[CCOLAMD_STATUS];
  for (int k = 0; k < num_cols; ++k) order[k] = p[k];
  return order;
}

namespace {

// CHOLMOD on the upper triangle, in A's order (reorder false: the
// incremental solver's) or AMD's; L copied out with its full pattern.
Status Factor(const Eigen::SparseMatrix<double>& upper, bool reorder, Eigen::SparseMatrix<double>* L,
              std::vector<int>* order, int* failed_column) {
  RISE_CHECK(upper.isCompressed() && upper.rows() == upper.cols());
  *failed_column = -1;
  const int n = static_cast<int>(upper.cols());
  if (order != nullptr) order->clear();
  if (n == 0) {  // nothing to estimate (every variable constant): CHOLMOD rejects n = 0.
    *L = Eigen::SparseMatrix<double>(0, 0);
    return Status::Ok();
  }
  cholmod_common common;
  cholmod_start(&common);
  common.nmethods = 1;
  common.method[0].ordering = reorder ? CHOLMOD_AMD : CHOLMOD_NATURAL;
  common.postorder = reorder ? 1 : 0;  // without reordering keep the caller's order exactly: R's columns are the engine's.
  common.supernodal = reorder ? CHOLMOD_SUPERNODAL : CHOLMOD_AUTO;
  common.final_ll = 1;
  common.quick_return_if_not_posdef = 1;
  common.print = 0;
  cholmod_sparse A;
  A.nrow = n;
  A.ncol = n;
  A.nzmax = upper.nonZeros();
  A.p = const_cast<int*>(upper.outerIndexPtr());
  A.i = const_cast<int*>(upper.innerIndexPtr());
  A.nz = nullptr;
  A.x = const_cast<double*>(upper.valuePtr());
  A.z = nullptr;
  A.stype = 1;
  A.itype = CHOLMOD_INT;
  A.xtype = CHOLMOD_REAL;
  A.dtype = CHOLMOD_DOUBLE;
  A.sorted = 1;
  A.packed = 1;
  cholmod_factor* F = cholmod_analyze(&A, &common);
  if (F == nullptr) {  // CHOLMOD_TOO_LARGE (32-bit indices) or out of memory: a valid but huge problem
    const int status = common.status;
    cholmod_finish(&common);
    return Status::Numerical("CHOLMOD cannot analyze J^T J (" + std::to_string(n) + " columns, status " +
                             std::to_string(status) + ": too large for 32-bit indices, or out of memory)");
  }
  cholmod_factorize(&A, F, &common);
  const int* perm = static_cast<const int*>(F->Perm);
  Status status = Status::Ok();
  if (common.status == CHOLMOD_NOT_POSDEF || F->minor < F->n) {
    const int minor = static_cast<int>(F->minor);
    *failed_column = perm != nullptr && minor < n ? perm[minor] : minor;
    status = Status::Numerical("CHOLMOD: J^T J is not positive definite (breakdown at column " +
                               std::to_string(*failed_column) + ")");
  } else if (common.status < CHOLMOD_OK) {
    status = Status::Numerical("CHOLMOD factorization failed with status " + std::to_string(common.status));
  } else {
    cholmod_sparse* S = cholmod_factor_to_sparse(F, &common);
    if (S == nullptr) {
      const int cstatus = common.status;
      cholmod_free_factor(&F, &common);
      cholmod_finish(&common);
      return Status::Numerical("CHOLMOD cannot convert the factor of J^T J (status " + std::to_string(cstatus) +
                               ": too large for 32-bit indices, or out of memory)");
    }
    if (reorder) {
      order->assign(perm, perm + n);
    } else {
      for (int k = 0; perm != nullptr && k < n; ++k) RISE_CHECK(perm[k] == k) << "CHOLMOD permuted a natural ordering";
    }
    const int* sp = static_cast<const int*>(S->p);
    const int* si = static_cast<const int*>(S->i);
    const double* sx = static_cast<const double*>(S->x);
    *L = Eigen::SparseMatrix<double>(n, n);
    L->resizeNonZeros(sp[n]);
    std::memcpy(L->outerIndexPtr(), sp, sizeof(int) * (n + 1));
    std::memcpy(L->innerIndexPtr(), si, sizeof(int) * sp[n]);
    std::memcpy(L->valuePtr(), sx, sizeof(double) * sp[n]);
    cholmod_free_sparse(&S, &common);
  }
  cholmod_free_factor(&F, &common);
  cholmod_finish(&common);
  return status;
}

}  // namespace

Status FactorLowerCholesky(const Eigen::SparseMatrix<double>& upper, Eigen::SparseMatrix<double>* L, int* failed_column) {
  return Factor(upper, /*reorder=*/false, L, nullptr, failed_column);
}

Status FactorLowerCholeskyOrdered(const Eigen::SparseMatrix<double>& upper, Eigen::SparseMatrix<double>* L,
                                  std::vector<int>* order, int* failed_column) {
  return Factor(upper, /*reorder=*/true, L, order, failed_column);
}

}  // namespace rise
