// SPDX-License-Identifier: BSD-3-Clause
#include "cholmod_cholesky.h"

#include <cstring>
#include <string>

#include <cholmod.h>

#include "rise/core/check.h"

namespace rise::internal {

struct CholmodCholesky::Impl {
  cholmod_common common;
  cholmod_sparse* A = nullptr;
  cholmod_factor* L = nullptr;
  int n = 0;
  // A valid but huge system (32-bit indices overflow, CHOLMOD_TOO_LARGE) or
  // no memory for the analysis: every Factorize reports it.
  Status setup = Status::Ok();
};

CholmodCholesky::CholmodCholesky(int n, std::vector<int> col_ptr, std::vector<int> row_idx)
    : impl_(new Impl) {
  Impl& m = *impl_;
  m.n = n;
  cholmod_start(&m.common);
  m.common.supernodal = CHOLMOD_SUPERNODAL;
  // AMD only: METIS is slower to analyze at the reduced camera system's sizes.
  m.common.nmethods = 1;
  m.common.method[0].ordering = CHOLMOD_AMD;
  m.common.postorder = 1;
  m.common.quick_return_if_not_posdef = 1;
  m.common.print = 0;
  const int nnz = col_ptr[n];
  m.A = cholmod_allocate_sparse(n, n, nnz, /*sorted=*/1, /*packed=*/1, /*stype=*/1, CHOLMOD_REAL, &m.common);
  if (m.A == nullptr) {
    m.setup = Status::Numerical("CHOLMOD cannot allocate the reduced system (" + std::to_string(nnz) +
                                " nonzeros, status " + std::to_string(m.common.status) + ")");
    return;
  }
  std::memcpy(m.A->p, col_ptr.data(), sizeof(int) * (n + 1));
  std::memcpy(m.A->i, row_idx.data(), sizeof(int) * nnz);
  std::memset(m.A->x, 0, sizeof(double) * nnz);
  m.L = cholmod_analyze(m.A, &m.common);
  if (m.L == nullptr) {
    m.setup = Status::Numerical("CHOLMOD cannot analyze the reduced system (" + std::to_string(n) + " columns, status " +
                                std::to_string(m.common.status) + ": too large for 32-bit indices, or out of memory)");
  }
}

CholmodCholesky::~CholmodCholesky() {
  Impl& m = *impl_;
  if (m.L != nullptr) cholmod_free_factor(&m.L, &m.common);
  if (m.A != nullptr) cholmod_free_sparse(&m.A, &m.common);
  cholmod_finish(&m.common);
}

Status CholmodCholesky::Factorize(const std::vector<double>& values, int* failed_column) {
  Impl& m = *impl_;
  *failed_column = -1;
  if (!m.setup.ok()) return m.setup;
  std::memcpy(m.A->x, values.data(), sizeof(double) * values.size());
  cholmod_factorize(m.A, m.L, &m.common);
  if (m.common.status == CHOLMOD_NOT_POSDEF || m.L->minor < m.L->n) {
    const int minor = static_cast<int>(m.L->minor);
    const int* perm = static_cast<const int*>(m.L->Perm);
    *failed_column = (perm != nullptr && minor < m.n) ? perm[minor] : minor;
    return Status::Numerical("CHOLMOD: the reduced system is not positive definite (breakdown at column " +
                             std::to_string(*failed_column) + ")");
  }
  if (m.common.status < CHOLMOD_OK) {
    return Status::Numerical("CHOLMOD factorization failed with status " + std::to_string(m.common.status));
  }
  return Status::Ok();
}

void CholmodCholesky::Solve(const Eigen::VectorXd& b, Eigen::VectorXd* x) {
  Impl& m = *impl_;
  cholmod_dense B;
  B.nrow = m.n;
  B.ncol = 1;
  B.nzmax = m.n;
  B.d = m.n;
  B.x = const_cast<double*>(b.data());
  B.z = nullptr;
  B.xtype = CHOLMOD_REAL;
  B.dtype = CHOLMOD_DOUBLE;
  cholmod_dense* X = cholmod_solve(CHOLMOD_A, m.L, &B, &m.common);
  RISE_CHECK(X != nullptr) << "cholmod_solve failed, status " << m.common.status;
  x->resize(m.n);
  std::memcpy(x->data(), X->x, sizeof(double) * m.n);
  cholmod_free_dense(&X, &m.common);
}

}  // namespace rise::internal
