// SPDX-License-Identifier: BSD-3-Clause
#include "rise/linear/marginals.h"

#include <algorithm>
#include <cstring>
#include <numeric>
#include <string>

#include "rise/core/check.h"
#include "rise/linear/sparse_cholesky.h"

namespace rise {

Result<Eigen::SparseMatrix<double>> InverseOnFactorPattern(const Eigen::SparseMatrix<double>& L) {
  if (!L.isCompressed() || L.rows() != L.cols()) {
    return Status::InvalidArgument("InverseOnFactorPattern: L must be square and compressed");
  }
  const int n = static_cast<int>(L.cols());
  Eigen::SparseMatrix<double> Z = L;
  const int* outer = L.outerIndexPtr();
  const int* inner = L.innerIndexPtr();
  const double* lx = L.valuePtr();
  double* zx = Z.valuePtr();
  // pos[i]: where row i sits in the current column's pattern, -1 elsewhere.
  std::vector<int> pos(n, -1);
  std::vector<double> acc;
  // L^T Z = L^-1 is lower triangular with diagonal 1 / L_jj, so column j of Z
  // below the diagonal needs only Z's later columns, on rows of L's column j.
  for (int j = n - 1; j >= 0; --j) {
    const int b = outer[j];
    const int e = outer[j + 1];
    if (!(e > b && inner[b] == j && lx[b] != 0.0)) {
      return Status::InvalidArgument("InverseOnFactorPattern: column " + std::to_string(j) +
                                     " of L does not start with a nonzero diagonal");
    }
    for (int p = b + 1; p < e; ++p) pos[inner[p]] = p - b;
    acc.assign(e - b, 0.0);
    // acc_i = sum_k L_kj Z_ki over k, i in the pattern; each (k, i) pair with
    // k < i is read once from column k of Z and serves both acc_i and acc_k.
    for (int p = b + 1; p < e; ++p) {
      const int k = inner[p];
      const double lkj = lx[p];
      const int kb = outer[k];
      const int ke = outer[k + 1];
      acc[p - b] += lkj * zx[kb];
      int matched = 0;
      for (int q = kb + 1; q < ke; ++q) {
        const int t = pos[inner[q]];
        if (t < 0) continue;
        acc[t] += lkj * zx[q];
        acc[p - b] += lx[b + t] * zx[q];
        ++matched;
      }
      // A factor's pattern is closed under elimination (column k holds every
      // later row of column j); a pattern that is not would give a wrong Z.
      if (matched != e - p - 1) {
        for (int r = b + 1; r < e; ++r) pos[inner[r]] = -1;
        return Status::InvalidArgument("InverseOnFactorPattern: the pattern of L is not closed under elimination "
                                       "(column " + std::to_string(k) + " lacks rows of column " +
                                       std::to_string(j) + ")");
      }
    }
    double diagonal_sum = 0.0;
    for (int p = b + 1; p < e; ++p) {
      zx[p] = -acc[p - b] / lx[b];
      diagonal_sum += lx[p] * zx[p];
    }
    zx[b] = (1.0 / lx[b] - diagonal_sum) / lx[b];
    for (int p = b + 1; p < e; ++p) pos[inner[p]] = -1;
  }
  return Z;
}

namespace {

// Z(r, c) of the lower triangle, r >= c, on the pattern (0 if absent: the
// caller asks only for entries a factor's pattern holds).
double LowerEntry(const Eigen::SparseMatrix<double>& Z, int r, int c) {
  const int* inner = Z.innerIndexPtr();
  const int b = Z.outerIndexPtr()[c];
  const int e = Z.outerIndexPtr()[c + 1];
  const int* it = std::lower_bound(inner + b, inner + e, r);
  return (it != inner + e && *it == r) ? Z.valuePtr()[it - inner] : 0.0;
}

// The dim x dim block of Z at (first, first) of the original order, Z in the
// order position[] maps to.
Eigen::MatrixXd DiagonalBlock(const Eigen::SparseMatrix<double>& Z, const std::vector<int>* position, int first,
                              int dim) {
  Eigen::MatrixXd block(dim, dim);
  for (int a = 0; a < dim; ++a) {
    for (int c = 0; c <= a; ++c) {
      const int pa = position != nullptr ? (*position)[first + a] : first + a;
      const int pc = position != nullptr ? (*position)[first + c] : first + c;
      block(a, c) = block(c, a) = LowerEntry(Z, std::max(pa, pc), std::min(pa, pc));
    }
  }
  return block;
}

}  // namespace

Result<MarginalBlocks> ComputeMarginalBlocks(const Eigen::SparseMatrix<double>& a_upper,
                                             const std::vector<int>& block_start,
                                             const std::vector<int>& wanted,
                                             const MarginalBlocksOptions& options,
                                             int* failed_column) {
  if (failed_column != nullptr) *failed_column = -1;
  const int n = static_cast<int>(a_upper.cols());
  RISE_CHECK(a_upper.rows() == n && !block_start.empty() && block_start.back() == n);
  const int num_blocks = static_cast<int>(block_start.size()) - 1;
  for (int w : wanted) RISE_CHECK(w >= 0 && w < num_blocks);
  MarginalBlocks out;
  if (n == 0) {
    out.blocks.assign(wanted.size(), Eigen::MatrixXd());
    return out;
  }
  Eigen::SparseMatrix<double> A = a_upper.triangularView<Eigen::Upper>();
  A.makeCompressed();
  const Eigen::VectorXd diagonal = A.diagonal();
  Eigen::SparseMatrix<double> L;
  std::vector<int> perm;
  int column = -1;
  if (Status s = FactorLowerCholeskyOrdered(A, &L, &perm, &column); !s.ok()) {
    if (failed_column != nullptr) *failed_column = column;
    return Status::Numerical("the information matrix is not positive definite" +
                             (column >= 0 ? " (breakdown at column " + std::to_string(column) + ")" : std::string()));
  }
  for (int k = 0; k < n; ++k) {
    const double pivot = L.valuePtr()[L.outerIndexPtr()[k]];
    const int c = perm[k];
    if (!(pivot > 0.0 && pivot * pivot >= options.min_pivot_ratio * diagonal[c])) {
      if (failed_column != nullptr) *failed_column = c;
      return Status::Numerical("the information matrix is rank deficient (pivot^2 / diagonal = " +
                               std::to_string(pivot * pivot / diagonal[c]) + " at column " + std::to_string(c) + ")");
    }
  }
  out.factor_nonzeros = L.nonZeros();
  Result<Eigen::SparseMatrix<double>> Z = InverseOnFactorPattern(L);
  if (!Z.ok()) return Z.status();  // CHOLMOD keeps the symbolic pattern: a bug if it happens.
  std::vector<int> position(n);
  for (int k = 0; k < n; ++k) position[perm[k]] = k;
  out.blocks.reserve(wanted.size());
  for (int w : wanted) out.blocks.push_back(DiagonalBlock(*Z, &position, block_start[w], block_start[w + 1] - block_start[w]));
  return out;
}

Result<std::vector<Eigen::MatrixXd>> MarginalBlocksOfFactor(const Eigen::SparseMatrix<double>& L,
                                                            const std::vector<std::pair<int, int>>& blocks) {
  for (const auto& [first, dim] : blocks) {
    if (first < 0 || dim < 0 || first + dim > L.cols()) {
      return Status::InvalidArgument("MarginalBlocksOfFactor: block (" + std::to_string(first) + ", " +
                                     std::to_string(dim) + ") outside the factor's " + std::to_string(L.cols()) +
                                     " columns");
    }
  }
  Result<Eigen::SparseMatrix<double>> Z = InverseOnFactorPattern(L);
  if (!Z.ok()) return Z.status();
  std::vector<Eigen::MatrixXd> out;
  out.reserve(blocks.size());
  for (const auto& [first, dim] : blocks) out.push_back(DiagonalBlock(*Z, nullptr, first, dim));
  return out;
}

}  // namespace rise
