// SPDX-License-Identifier: BSD-3-Clause
// Reading SchurSquareRootFactor once it is factored: back-substitution and
// R v in one pass over the point blocks, and the diagnostics and dense form
// (SquareRootInformation); building and updating R is in
// schur_square_root_factor.cc.
#include "rise/linear/schur_square_root_factor.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "rise/core/check.h"
#include "rise/core/parallel.h"

#include "schur_kernels.h"

namespace rise {
using internal::AccumulateBlock;
using internal::AccumulateRows;

Eigen::VectorXd SchurSquareRootFactor::Solve() const {
  Eigen::VectorXd h;
  PointPass(nullptr, &h, nullptr);
  return h;
}

void SchurSquareRootFactor::SolveAndMultiply(const Eigen::VectorXd& v, Eigen::VectorXd* h, Eigen::VectorXd* Rv) const {
  PointPass(&v, h, Rv);
}

void SchurSquareRootFactor::PointPass(const Eigen::VectorXd* v, Eigen::VectorXd* h, Eigen::VectorXd* Rv) const {
  // The root first: h_c = L^-T d_c, (R v)_c = L^T v_c; then every point's
  // rows in one parallel pass (its block is read once for both).
  RISE_CHECK(root_current_) << "the root is not factored (Factorize(stats, false) left it for later)";
  Eigen::VectorXd hc, vc;
  if (h != nullptr) {
    h->resize(n_cols_);
    hc = d_.tail(n_root_);
    if (n_root_ > 0) L_.topLeftCorner(n_root_, n_root_).triangularView<Eigen::Lower>().transpose().solveInPlace(hc);
    for (int var : root_vars_) {
      const Variable& rv = vars_[var];
      h->segment(rv.col, rv.dim) = hc.segment(rv.root_col, rv.dim);
    }
  }
  // A v that is zero on the root (the difference of two steps that agree on
  // every camera) reads no R_pc, and a point whose part of v is zero reads
  // nothing: the products with zero would add exact zeros.
  bool root_zero = false;
  if (Rv != nullptr) {
    RISE_CHECK(v != nullptr && v->size() == n_cols_) << "R v needs v of " << n_cols_;
    Rv->resize(point_rows_ + n_root_);
    vc.resize(n_root_);
    for (int var : root_vars_) {
      const Variable& rv = vars_[var];
      vc.segment(rv.root_col, rv.dim) = v->segment(rv.col, rv.dim);
    }
    root_zero = vc.isZero(0.0);
    if (root_zero) {
      Rv->tail(n_root_).setZero();
    } else {
      Rv->tail(n_root_).noalias() = L_.topLeftCorner(n_root_, n_root_).triangularView<Eigen::Lower>().transpose() * vc;
    }
  }
  ParallelFor(num_points(), options_.num_threads, [&](int begin, int end, int) {
    for (int p = begin; p < end; ++p) {
      const Point& P = points_[p];
      const int col = vars_[P.var].col;
      const int dim = P.dim;
      if (!P.in_root) {
        if (h != nullptr) h->segment(col, dim).setConstant(std::numeric_limits<double>::quiet_NaN());
        if (Rv != nullptr) Rv->segment(P.row, dim).setZero();
        continue;
      }
      const int stride = dim + P.width;
      const double* B = BlockOf(P);
      const RootRef* refs = RefsOf(P);
      if (h != nullptr) {
        double rhs[kMaxPointDim];
        const double* dp = B + dim * stride;
        // A BA point's three entries by hand: GCC made the loop a call to
        // memcpy, 2% of a dubrovnik-16 update for 24 bytes per point.
        if (dim == 3) {
          rhs[0] = dp[0], rhs[1] = dp[1], rhs[2] = dp[2];
        } else {
          for (int i = 0; i < dim; ++i) rhs[i] = dp[i];
        }
        for (int a = 0; a < P.num_roots; ++a) {
          if (dim == 3 && refs[a].dim == 9) {
            AccumulateRows<9>(B + dim + refs[a].offset, stride, 3, hc.data() + refs[a].root_col, -1.0, rhs);
          } else {
            AccumulateBlock(
                B + dim + refs[a].offset, stride, dim, refs[a].dim, hc.data() + refs[a].root_col, -1.0, rhs);
          }
        }
        double* x = h->data() + col;
        for (int i = dim - 1; i >= 0; --i) {
          const double* row = B + i * stride;
          double s = rhs[i];
          for (int j = i + 1; j < dim; ++j) s -= row[j] * x[j];
          x[i] = s / row[i];
        }
      }
      if (Rv != nullptr) {
        double* o = Rv->data() + P.row;
        const double* x = v->data() + col;
        if (root_zero) {
          bool zero = true;
          for (int i = 0; i < dim; ++i) zero = zero && x[i] == 0.0;
          if (zero) {
            for (int i = 0; i < dim; ++i) o[i] = 0.0;
            continue;
          }
        }
        for (int i = 0; i < dim; ++i) {
          const double* row = B + i * stride;
          double s = 0.0;
          for (int j = i; j < dim; ++j) s += row[j] * x[j];
          o[i] = s;
        }
        for (int a = 0; a < P.num_roots && !root_zero; ++a) {
          if (dim == 3 && refs[a].dim == 9) {
            AccumulateRows<9>(B + dim + refs[a].offset, stride, 3, vc.data() + refs[a].root_col, 1.0, o);
          } else {
            AccumulateBlock(B + dim + refs[a].offset, stride, dim, refs[a].dim, vc.data() + refs[a].root_col, 1.0, o);
          }
        }
      }
    }
  });
}

Eigen::VectorXd SchurSquareRootFactor::MultiplyTransposed(const Eigen::VectorXd& y) const {
  RISE_CHECK(root_current_) << "the root is not factored (Factorize(stats, false) left it for later)";
  RISE_CHECK(y.size() == point_rows_ + n_root_) << "R^T y needs y of " << point_rows_ + n_root_;
  Eigen::VectorXd out = Eigen::VectorXd::Zero(n_cols_);
  // (R^T y)_c = L y_c + sum_p R_pc^T y_p: each thread sums its points' part
  // of the root into its own vector.
  std::vector<Eigen::VectorXd> root_part(std::max(1, NumChunks(num_points(), options_.num_threads)),
                                         Eigen::VectorXd::Zero(n_root_));
  ParallelFor(num_points(), options_.num_threads, [&](int begin, int end, int thread) {
    Eigen::VectorXd& rc = root_part[thread];
    for (int p = begin; p < end; ++p) {
      const Point& P = points_[p];
      if (!P.in_root) continue;
      const int dim = P.dim;
      const int stride = dim + P.width;
      const double* B = BlockOf(P);
      const RootRef* refs = RefsOf(P);
      const double* yp = y.data() + P.row;
      double* o = out.data() + vars_[P.var].col;
      for (int i = 0; i < dim; ++i) {
        const double* row = B + i * stride;
        for (int j = i; j < dim; ++j) o[j] += row[j] * yp[i];
        for (int a = 0; a < P.num_roots; ++a) {
          const double* r = row + dim + refs[a].offset;
          double* t = rc.data() + refs[a].root_col;
          for (int x = 0; x < refs[a].dim; ++x) t[x] += r[x] * yp[i];
        }
      }
    }
  });
  Eigen::VectorXd rc = L_.topLeftCorner(n_root_, n_root_).triangularView<Eigen::Lower>() * y.tail(n_root_);
  for (const Eigen::VectorXd& part : root_part) rc += part;
  for (int var : root_vars_) {
    const Variable& rv = vars_[var];
    out.segment(rv.col, rv.dim) = rc.segment(rv.root_col, rv.dim);
  }
  return out;
}

Eigen::VectorXd SchurSquareRootFactor::Multiply(const Eigen::VectorXd& v) const {
  Eigen::VectorXd out;
  PointPass(&v, nullptr, &out);
  return out;
}

double SchurSquareRootFactor::DiagonalRatio() const {
  if (!root_factored()) return n_cols_ == 0 ? 1.0 : 0.0;
  double ratio = 1.0;
  for (const Point& P : points_) {
    const int col = vars_[P.var].col;
    for (int i = 0; i < P.dim; ++i) {
      const double c = colsq_[col + i];
      if (!P.in_root || !(c > 0.0) || !std::isfinite(c)) return 0.0;
      ratio = std::min(ratio, std::abs(BlockOf(P)[i * (P.dim + P.width) + i]) / std::sqrt(c));
    }
  }
  for (int var : root_vars_) {
    const Variable& rv = vars_[var];
    for (int x = 0; x < rv.dim; ++x) {
      const double c = colsq_[rv.col + x];
      const double l = L_(rv.root_col + x, rv.root_col + x);
      if (!(c > 0.0) || !std::isfinite(c) || !std::isfinite(l)) return 0.0;
      ratio = std::min(ratio, std::abs(l) / std::sqrt(c));
    }
  }
  return ratio;
}

int SchurSquareRootFactor::FirstZeroDiagonal() const {
  int first = -1;
  auto note = [&](int col) {
    if (first < 0 || col < first) first = col;
  };
  for (const Point& P : points_) {
    for (int i = 0; i < P.dim; ++i) {
      if (!P.in_root || BlockOf(P)[i * (P.dim + P.width) + i] == 0.0) note(vars_[P.var].col + i);
    }
  }
  for (int var : root_vars_) {
    const Variable& rv = vars_[var];
    for (int x = 0; x < rv.dim; ++x) {
      if (!root_factored() || L_(rv.root_col + x, rv.root_col + x) == 0.0) note(rv.col + x);
    }
  }
  return first;
}

long long SchurSquareRootFactor::nonzeros() const {
  long long nnz = static_cast<long long>(n_root_) * (n_root_ + 1) / 2;
  for (const Point& P : points_)
    nnz += static_cast<long long>(P.dim) * (P.dim + 1) / 2 + static_cast<long long>(P.dim) * P.width;
  return nnz;
}

Eigen::MatrixXd SchurSquareRootFactor::ToDense() const {
  Eigen::MatrixXd R = Eigen::MatrixXd::Zero(point_rows_ + n_root_, n_cols_);
  for (const Point& P : points_) {
    if (!P.in_root) continue;
    const int col = vars_[P.var].col;
    const int stride = P.dim + P.width;
    const double* B = BlockOf(P);
    for (int i = 0; i < P.dim; ++i) {
      for (int j = 0; j < P.dim; ++j) R(P.row + i, col + j) = B[i * stride + j];
      for (int a = 0; a < P.num_roots; ++a) {
        const RootRef& ref = RefsOf(P)[a];
        const Variable& rv = vars_[ref.var];
        for (int c = 0; c < rv.dim; ++c) R(P.row + i, rv.col + c) = B[i * stride + P.dim + ref.offset + c];
      }
    }
  }
  for (int va : root_vars_) {
    const Variable& a = vars_[va];
    for (int vb : root_vars_) {
      const Variable& b = vars_[vb];
      if (b.root_col < a.root_col) continue;
      // R_cc = L^T: row (a, x), column (b, y) holds L(b.root_col + y, a.root_col + x).
      for (int x = 0; x < a.dim; ++x) {
        for (int y = 0; y < b.dim; ++y) {
          if (b.root_col + y < a.root_col + x) continue;
          R(point_rows_ + a.root_col + x, b.col + y) = L_(b.root_col + y, a.root_col + x);
        }
      }
    }
  }
  return R;
}

}  // namespace rise
