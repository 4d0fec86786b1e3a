// SPDX-License-Identifier: BSD-3-Clause
// SPQR path: QR of the stacked system [J; sqrt(D)] with COLAMD ordering, the
// paper's R-factor route (Sec. III-A). Slower than the Schur path for BA; it
// is here as an independent check and for problems without a point structure.
#include <sstream>

#include <SuiteSparseQR.hpp>

#include "rise/core/check.h"
#include "schur_complement.h"

namespace rise {
namespace internal {
namespace {

class SparseQrSolver final : public LinearSolver {
 public:
  explicit SparseQrSolver(const ParameterLayout& layout) : layout_(&layout) { cholmod_l_start(&common_); }
  ~SparseQrSolver() override { cholmod_l_finish(&common_); }

  Status Solve(const BlockJacobian& J, const Eigen::VectorXd& D, Eigen::VectorXd* x) override {
    const long m = J.num_rows();
    const long n = layout_->num_params;
    long nnz = n;
    for (int f = 0; f < J.num_factors(); ++f) {
      for (int s = 0; s < J.num_slots(f); ++s) {
        if (J.slot_block(f, s) != nullptr) nnz += static_cast<long>(J.residual_dim(f)) * J.slot_dim(f, s);
      }
    }
    cholmod_triplet* T = cholmod_l_allocate_triplet(m + n, n, nnz, 0, CHOLMOD_REAL, &common_);
    RISE_CHECK(T != nullptr);
    auto* Ti = static_cast<SuiteSparse_long*>(T->i);
    auto* Tj = static_cast<SuiteSparse_long*>(T->j);
    auto* Tx = static_cast<double*>(T->x);
    long k = 0;
    for (int f = 0; f < J.num_factors(); ++f) {
      const int rows = J.residual_dim(f);
      for (int s = 0; s < J.num_slots(f); ++s) {
        const double* B = J.slot_block(f, s);
        if (B == nullptr) continue;
        const int d = J.slot_dim(f, s);
        for (int i = 0; i < rows; ++i) {
          for (int j = 0; j < d; ++j) {
            Ti[k] = J.row_offset(f) + i, Tj[k] = J.slot_col(f, s) + j, Tx[k] = B[i * d + j];
            ++k;
          }
        }
      }
    }
    for (long j = 0; j < n; ++j) {
      Ti[k] = m + j, Tj[k] = j, Tx[k] = std::sqrt(std::max(D[j], 0.0));
      ++k;
    }
    T->nnz = k;
    cholmod_sparse* A = cholmod_l_triplet_to_sparse(T, k, &common_);
    cholmod_l_free_triplet(&T, &common_);
    cholmod_dense* B = cholmod_l_zeros(m + n, 1, CHOLMOD_REAL, &common_);
    auto* Bx = static_cast<double*>(B->x);
    for (long i = 0; i < m; ++i) Bx[i] = -J.residuals()[i];
    cholmod_dense* X = SuiteSparseQR<double>(SPQR_ORDERING_COLAMD, SPQR_DEFAULT_TOL, A, B, &common_);
    const long rank = common_.SPQR_istat[4];
    Status status;
    if (X == nullptr) {
      status = Status::Numerical("SPQR failed with status " + std::to_string(common_.status));
    } else if (rank < n) {
      std::ostringstream os;
      os << "SPQR: the stacked Jacobian has numerical rank " << rank << " < " << n
         << " columns; the system is rank deficient";
      status = Status::Numerical(os.str());
    } else {
      x->resize(n);
      const auto* Xx = static_cast<const double*>(X->x);
      for (long j = 0; j < n; ++j) (*x)[j] = Xx[j];
      if (!x->allFinite()) status = Status::Numerical("SPQR produced a non-finite step");
    }
    if (X != nullptr) cholmod_l_free_dense(&X, &common_);
    cholmod_l_free_dense(&B, &common_);
    cholmod_l_free_sparse(&A, &common_);
    return status;
  }
  std::string name() const override { return "sparse-qr"; }

 private:
  const ParameterLayout* layout_;
  cholmod_common common_;
};

}  // namespace
}  // namespace internal

std::unique_ptr<LinearSolver> MakeLinearSolver(const Problem& problem,
                                               const ParameterLayout& layout,
                                               const LinearSolverOptions& options) {
  if (options.type == LinearSolverType::kSparseQr) return std::make_unique<internal::SparseQrSolver>(layout);
  return std::make_unique<internal::SchurComplementSolver>(problem, layout, options);
}

const char* LinearSolverTypeName(LinearSolverType type) {
  return type == LinearSolverType::kSparseQr ? "sparse-qr" : "schur";
}

}  // namespace rise
