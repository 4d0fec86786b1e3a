// SPDX-License-Identifier: BSD-3-Clause
#include "rise/linear/schur_square_root_factor.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <new>
#include <sstream>

#include <sys/mman.h>

#include <Eigen/Cholesky>

#include "rise/core/check.h"
#include "rise/core/parallel.h"
#include "rise/core/timer.h"

namespace rise {
namespace internal {

void* AllocateChunk(std::size_t bytes) {
  constexpr std::size_t kHuge = std::size_t{2} << 20;
  const std::size_t rounded = (bytes + kHuge - 1) / kHuge * kHuge;
  void* p = std::aligned_alloc(kHuge, rounded);
  if (p == nullptr) throw std::bad_alloc();
#ifdef MADV_HUGEPAGE
  madvise(p, rounded, MADV_HUGEPAGE);  // advice only: without THP the pages are ordinary.
#endif
  return p;
}

void FreeChunk(void* p) { std::free(p); }

}  // namespace internal

namespace {

// A pivot this small against its column's norm counts as singular, as
// IncrementalOptions::singular_tolerance does for the whole factor: rounding
// in a rank-deficient block leaves pivots near 1e-16 of its scale.
constexpr double kSingularPivot = 1e-12;

// S(rc_a + x, rc_b + y) += c * sum_i A_i[x] B_i[y], A_i = A + i * stride_a
// (da values), B_i = B + i * stride_b (db values): the rank-`rows` product
// that every update of the root is made of. S is column-major, leading
// dimension ld.
void AddOuter(double* S, int ld, int rc_a, int rc_b, const double* A, int stride_a, const double* B, int stride_b,
              int rows, int da, int db, double c) {
  for (int y = 0; y < db; ++y) {
    double* col = S + static_cast<long>(rc_b + y) * ld + rc_a;
    for (int i = 0; i < rows; ++i) {
      const double coef = c * B[i * stride_b + y];
      if (coef == 0.0) continue;
      const double* a = A + i * stride_a;
      for (int x = 0; x < da; ++x) col[x] += coef * a[x];
    }
  }
}

// AddOuter for sizes known at compile time (BA's 3 x 9 point rows, 2 x 9
// reprojection rows, SE(3) poses): unrolled and vectorized.
template <int Rows, int DA, int DB>
void AddOuterFixed(double* S, int ld, int rc_a, int rc_b, const double* A, int stride_a, const double* B,
                   int stride_b, double c) {
  using RowMajorA = Eigen::Matrix<double, Rows, DA, Eigen::RowMajor>;
  using RowMajorB = Eigen::Matrix<double, Rows, DB, Eigen::RowMajor>;
  const Eigen::Map<const RowMajorA, 0, Eigen::OuterStride<>> a(A, Eigen::OuterStride<>(stride_a));
  const Eigen::Map<const RowMajorB, 0, Eigen::OuterStride<>> b(B, Eigen::OuterStride<>(stride_b));
  Eigen::Map<Eigen::Matrix<double, DA, DB>, 0, Eigen::OuterStride<>> block(S + static_cast<long>(rc_b) * ld + rc_a,
                                                                           Eigen::OuterStride<>(ld));
  block.noalias() += c * a.transpose().lazyProduct(b);
}

// Dispatches the common shapes to AddOuterFixed.
void AddOuterBlock(double* S, int ld, int rc_a, int rc_b, const double* A, int stride_a, const double* B,
                   int stride_b, int rows, int da, int db, double c) {
  if (rows == 6 && da == 9 && db == 9) return AddOuterFixed<6, 9, 9>(S, ld, rc_a, rc_b, A, stride_a, B, stride_b, c);
  if (rows == 3 && da == 9 && db == 9) return AddOuterFixed<3, 9, 9>(S, ld, rc_a, rc_b, A, stride_a, B, stride_b, c);
  if (rows == 6 && da == 6 && db == 6) return AddOuterFixed<6, 6, 6>(S, ld, rc_a, rc_b, A, stride_a, B, stride_b, c);
  if (rows == 2 && da == 9 && db == 9) return AddOuterFixed<2, 9, 9>(S, ld, rc_a, rc_b, A, stride_a, B, stride_b, c);
  if (rows == 3 && da == 6 && db == 6) return AddOuterFixed<3, 6, 6>(S, ld, rc_a, rc_b, A, stride_a, B, stride_b, c);
  if (rows == 2 && da == 6 && db == 6) return AddOuterFixed<2, 6, 6>(S, ld, rc_a, rc_b, A, stride_a, B, stride_b, c);
  AddOuter(S, ld, rc_a, rc_b, A, stride_a, B, stride_b, rows, da, db, c);
}

// out[i] += sign * sum_c A[i * stride + c] x[c] for i < rows, c < Cols: a
// point's rows of R_pc times one root variable's entries.
template <int Cols>
void AccumulateRows(const double* A, int stride, int rows, const double* x, double sign, double* out) {
  for (int i = 0; i < rows; ++i) {
    const double* a = A + i * stride;
    double s = 0.0;
    for (int c = 0; c < Cols; ++c) s += a[c] * x[c];
    out[i] += sign * s;
  }
}

void AccumulateBlock(const double* A, int stride, int rows, int cols, const double* x, double sign, double* out) {
  switch (cols) {
    case 9: return AccumulateRows<9>(A, stride, rows, x, sign, out);
    case 6: return AccumulateRows<6>(A, stride, rows, x, sign, out);
    case 3: return AccumulateRows<3>(A, stride, rows, x, sign, out);
    default:
      for (int i = 0; i < rows; ++i) {
        const double* a = A + i * stride;
        double s = 0.0;
        for (int c = 0; c < cols; ++c) s += a[c] * x[c];
        out[i] += sign * s;
      }
  }
}

// W(dim x da, row stride) += J_p^T J_a for a factor's k rows (J_p: k x dim,
// J_a: k x da, row-major): a point's coupling to one root variable.
void AccumulateCoupling(const double* Jp, const double* Ja, int k, int dim, int da, double* W, int stride) {
  if (k == 2 && dim == 3 && da == 9) {
    const Eigen::Map<const Eigen::Matrix<double, 2, 3, Eigen::RowMajor>> jp(Jp);
    const Eigen::Map<const Eigen::Matrix<double, 2, 9, Eigen::RowMajor>> ja(Ja);
    Eigen::Map<Eigen::Matrix<double, 3, 9, Eigen::RowMajor>, 0, Eigen::OuterStride<>> w(W, Eigen::OuterStride<>(stride));
    w.noalias() += jp.transpose().lazyProduct(ja);
    return;
  }
  for (int row = 0; row < k; ++row) {
    const double* jp = Jp + row * dim;
    const double* ja = Ja + row * da;
    for (int i = 0; i < dim; ++i) {
      double* w = W + i * stride;
      const double c = jp[i];
      if (c == 0.0) continue;
      for (int x = 0; x < da; ++x) w[x] += c * ja[x];
    }
  }
}

}  // namespace

SchurSquareRootFactor::SchurSquareRootFactor(const SchurFactorOptions& options) : options_(options) {}

int SchurSquareRootFactor::AddVariable(int dim, bool eliminated) {
  RISE_CHECK(dim > 0) << "dim " << dim;
  RISE_CHECK(!eliminated || dim <= kMaxPointDim) << "an eliminated variable has at most " << kMaxPointDim << " columns";
  const int index = num_variables();
  Variable v;
  v.dim = dim;
  v.col = n_cols_;
  n_cols_ += dim;
  if (eliminated) {
    Point p;
    p.var = index;
    p.dim = dim;
    p.row = point_rows_;
    point_rows_ += dim;
    v.point = static_cast<int>(points_.size());
    points_.push_back(std::move(p));
    point_dirty_.push_back(0);
  } else {
    v.root = static_cast<int>(root_vars_.size());
    v.root_col = n_root_;
    root_vars_.push_back(index);
    root_dirty_from_ = std::min(root_dirty_from_, n_root_);
    GrowRoot(n_root_ + dim);
  }
  vars_.push_back(v);
  const int old = static_cast<int>(g_.size());
  g_.conservativeResize(n_cols_);
  diag_.conservativeResize(n_cols_);
  g_.tail(n_cols_ - old).setZero();
  diag_.tail(n_cols_ - old).setZero();
  colsq_.resize(n_cols_, 0.0);
  return index;
}

void SchurSquareRootFactor::GrowRoot(int new_size) {
  if (new_size > S_.rows()) {
    // Capacity doubles: a camera at a time must not copy the root each time.
    const int capacity = std::max({new_size, 2 * static_cast<int>(S_.rows()), 64});
    Eigen::MatrixXd S = Eigen::MatrixXd::Zero(capacity, capacity);
    Eigen::MatrixXd L = Eigen::MatrixXd::Zero(capacity, capacity);
    S.topLeftCorner(n_root_, n_root_) = S_.topLeftCorner(n_root_, n_root_);
    L.topLeftCorner(n_root_, n_root_) = L_.topLeftCorner(n_root_, n_root_);
    S_.swap(S);
    L_.swap(L);
  }
  w_.conservativeResize(S_.rows());
  w_.segment(n_root_, new_size - n_root_).setZero();
  n_root_ = new_size;
}

void SchurSquareRootFactor::set_regularization(double regularization) {
  RISE_CHECK(regularization >= 0.0) << regularization;
  options_.regularization = regularization;
  rebuild_ = true;
}

Status SchurSquareRootFactor::SetFactor(int id, int k, const std::vector<int>& vars, const double* r,
                                        const double* const* jacobians) {
  RISE_CHECK(id >= 0 && id <= num_factors()) << "factor " << id << " of " << num_factors();
  RISE_CHECK(k > 0);
  if (id == num_factors()) {
    FactorRows f;
    f.k = k;
    f.vars = vars;
    for (size_t s = 0; s < vars.size(); ++s) {
      RISE_CHECK(vars[s] >= 0 && vars[s] < num_variables()) << "variable " << vars[s];
      if (vars_[vars[s]].point < 0) continue;
      if (f.point >= 0) {
        return Status::InvalidArgument("factor " + std::to_string(id) +
                                       " touches two eliminated variables: the Schur-structured factor needs every "
                                       "factor to touch at most one point");
      }
      f.point = vars_[vars[s]].point;
      f.point_slot = static_cast<int>(s);
    }
    // r, then one k x dim block per variable, in storage that never moves.
    int size = k;
    for (int v : vars) {
      f.block.push_back(size);
      size += k * vars_[v].dim;
    }
    f.data = rows_.Allocate(size);
    if (f.point >= 0) {
      points_[f.point].factors.push_back(id);
      points_[f.point].pending.push_back(id);
    }
    factors_.push_back(std::move(f));
    factor_queued_.push_back(0);
  } else {
    RISE_CHECK(factors_[id].vars == vars && factors_[id].k == k) << "factor " << id << " changed its variables";
    // Its old rows leave the root now; the new ones enter at Factorize.
    if (!rebuild_ && !factor_queued_[id]) FoldRootRows(id, -1.0, 0, 1);
    if (factors_[id].point >= 0) points_[factors_[id].point].replaced = true;
  }
  FactorRows& f = factors_[id];
  std::copy_n(r, k, f.data);
  for (size_t s = 0; s < vars.size(); ++s) {
    std::copy_n(jacobians[s], static_cast<size_t>(k) * vars_[vars[s]].dim, f.data + f.block[s]);
    const Variable& v = vars_[vars[s]];
    if (v.point < 0) root_dirty_from_ = std::min(root_dirty_from_, v.root_col);
  }
  if (!factor_queued_[id]) {
    factor_queued_[id] = 1;
    queued_.push_back(id);
  }
  if (f.point >= 0 && !point_dirty_[f.point]) {
    point_dirty_[f.point] = 1;
    dirty_points_.push_back(f.point);
  }
  return Status::Ok();
}

void SchurSquareRootFactor::FoldRootRows(int id, double sign, int part, int parts) {
  const FactorRows& f = factors_[id];
  const double* r = f.data;
  const int ld = static_cast<int>(S_.rows());
  const int slots = static_cast<int>(f.vars.size());
  for (int a = 0; a < slots; ++a) {
    if (a == f.point_slot) continue;
    const Variable& va = vars_[f.vars[a]];
    const double* Ja = f.data + f.block[a];
    if (va.root % parts == part) {
      for (int x = 0; x < va.dim; ++x) {
        double gx = 0.0, sq = 0.0;
        for (int row = 0; row < f.k; ++row) {
          const double j = Ja[row * va.dim + x];
          gx += j * r[row];
          sq += j * j;
        }
        g_[va.col + x] += sign * gx;
        diag_[va.col + x] += sign * sq;
      }
    }
    for (int b = 0; b < slots; ++b) {
      if (b == f.point_slot) continue;
      const Variable& vb = vars_[f.vars[b]];
      // The lower triangle: each pair of distinct variables once; a variable
      // in two slots gets both orientations of its cross term.
      if (vb.root_col > va.root_col || vb.root % parts != part) continue;
      AddOuterBlock(S_.data(), ld, va.root_col, vb.root_col, Ja, va.dim, f.data + f.block[b], vb.dim, f.k,
                    va.dim, vb.dim, sign);
    }
  }
}

void SchurSquareRootFactor::EliminatePoint(int p, Elimination* e) const {
  const Point& P = points_[p];
  const int dim = P.dim;
  e->roots.clear();
  for (int id : P.factors) {
    const FactorRows& f = factors_[id];
    for (size_t s = 0; s < f.vars.size(); ++s) {
      if (static_cast<int>(s) == f.point_slot) continue;
      const Variable& v = vars_[f.vars[s]];
      RootRef r;
      r.var = f.vars[s];
      r.root = v.root;
      r.root_col = v.root_col;
      r.dim = v.dim;
      e->roots.push_back(r);
    }
  }
  const auto by_column = [](const RootRef& a, const RootRef& b) { return a.root_col < b.root_col; };
  std::sort(e->roots.begin(), e->roots.end(), by_column);
  e->roots.erase(std::unique(e->roots.begin(), e->roots.end(),
                             [](const RootRef& a, const RootRef& b) { return a.var == b.var; }),
                 e->roots.end());
  e->width = 0;
  for (RootRef& r : e->roots) {
    r.offset = e->width;
    e->width += r.dim;
  }
  const int width = e->width;
  const int stride = dim + width;
  // C = sum J_p^T J_p (lower), b = -sum J_p^T r, W = sum J_p^T J_c, stored
  // as the right part of the block row so that one forward substitution by L
  // gives R_pc and d together.
  double C[kMaxPointDim * kMaxPointDim] = {};
  e->R.assign(static_cast<size_t>(dim) * stride, 0.0);
  e->d.assign(dim, 0.0);
  double* W = e->R.data() + dim;  // row i: W[i * stride + offset + x].
  for (int id : P.factors) {
    const FactorRows& f = factors_[id];
    const double* r = f.data;
    const double* Jp = f.data + f.block[f.point_slot];
    for (int row = 0; row < f.k; ++row) {
      const double* jp = Jp + row * dim;
      for (int i = 0; i < dim; ++i) {
        e->d[i] -= jp[i] * r[row];
        for (int j = 0; j <= i; ++j) C[i * dim + j] += jp[i] * jp[j];
      }
    }
    for (size_t s = 0; s < f.vars.size(); ++s) {
      if (static_cast<int>(s) == f.point_slot) continue;
      RootRef key;
      key.root_col = vars_[f.vars[s]].root_col;
      const RootRef& ref = *std::lower_bound(e->roots.begin(), e->roots.end(), key, by_column);
      AccumulateCoupling(Jp, f.data + f.block[s], f.k, dim, ref.dim, W + ref.offset, stride);
    }
  }
  e->g.resize(dim);
  e->diag.resize(dim);
  double max_diag = 0.0;
  e->givens = false;
  for (int i = 0; i < dim; ++i) {
    e->g[i] = -e->d[i];
    e->diag[i] = C[i * dim + i];
    e->prior[i] = options_.regularization * C[i * dim + i];
    C[i * dim + i] += e->prior[i];
    max_diag = std::max(max_diag, C[i * dim + i]);
  }
  // Cholesky C = L L^T, retried with damping (RISE) when not positive definite.
  double L[kMaxPointDim * kMaxPointDim];
  e->damping = 0.0;
  e->ok = false;
  for (double mu = 0.0;;) {
    bool ok = true;
    for (int i = 0; i < dim && ok; ++i) {
      for (int j = 0; j <= i; ++j) {
        double s = C[i * dim + j] + (i == j ? e->damping : 0.0);
        for (int q = 0; q < j; ++q) s -= L[i * dim + q] * L[j * dim + q];
        if (i == j) {
          const double scale = C[i * dim + i] + e->damping;
          if (!(s > 0.0) || !std::isfinite(s) || !(s > kSingularPivot * kSingularPivot * scale)) {
            ok = false;
            break;
          }
          L[i * dim + i] = std::sqrt(s);
        } else {
          L[i * dim + j] = s / L[j * dim + j];
        }
      }
    }
    if (ok) {
      e->ok = true;
      break;
    }
    if (!options_.damp_on_failure) return;
    mu = mu == 0.0 ? options_.damping_start : mu * 100.0;
    if (mu > options_.damping_max) return;
    e->damping = mu * std::max(max_diag, 1.0);
  }
  // [R_pp | R_pc] and d: R_pp = L^T; row i of [R_pc | d] by forward substitution with L.
  for (int i = 0; i < dim; ++i) {
    double* row = e->R.data() + i * stride;
    for (int q = 0; q < i; ++q) {
      const double l = L[i * dim + q];
      const double* prev = e->R.data() + q * stride + dim;
      for (int x = 0; x < width; ++x) row[dim + x] -= l * prev[x];
      e->d[i] -= l * e->d[q];
    }
    const double inv = 1.0 / L[i * dim + i];
    for (int x = 0; x < width; ++x) row[dim + x] *= inv;
    e->d[i] *= inv;
    for (int j = 0; j < dim; ++j) row[j] = j >= i ? L[j * dim + i] : 0.0;
  }
}

bool SchurSquareRootFactor::FoldPointRows(int p, Elimination* e) const {
  const Point& P = points_[p];
  const int dim = P.dim;
  const RootRef* old_refs = RefsOf(P);
  // Roots: the block's, and the new factors' (usually one new camera).
  e->roots.assign(old_refs, old_refs + P.num_roots);
  for (int id : P.pending) {
    const FactorRows& f = factors_[id];
    for (size_t s = 0; s < f.vars.size(); ++s) {
      if (static_cast<int>(s) == f.point_slot) continue;
      const Variable& v = vars_[f.vars[s]];
      RootRef r;
      r.var = f.vars[s];
      r.root = v.root;
      r.root_col = v.root_col;
      r.dim = v.dim;
      e->roots.push_back(r);
    }
  }
  const auto by_column = [](const RootRef& a, const RootRef& b) { return a.root_col < b.root_col; };
  std::sort(e->roots.begin(), e->roots.end(), by_column);
  e->roots.erase(std::unique(e->roots.begin(), e->roots.end(),
                             [](const RootRef& a, const RootRef& b) { return a.var == b.var; }),
                 e->roots.end());
  e->width = 0;
  for (RootRef& r : e->roots) {
    r.offset = e->width;
    e->width += r.dim;
  }
  const int width = e->width;
  const int stride = dim + width;
  // The stored block in the new column layout.
  e->R.assign(static_cast<size_t>(dim) * stride, 0.0);
  e->d.resize(dim);
  const double* B = BlockOf(P);
  const int old_stride = dim + P.width;
  for (int i = 0; i < dim; ++i) {
    std::copy_n(B + i * old_stride, dim, e->R.data() + i * stride);
    e->d[i] = B[dim * old_stride + i];
  }
  for (int a = 0, u = 0; a < P.num_roots; ++a) {
    while (e->roots[u].var != old_refs[a].var) ++u;
    for (int i = 0; i < dim; ++i) {
      std::copy_n(B + i * old_stride + dim + old_refs[a].offset, old_refs[a].dim,
                  e->R.data() + i * stride + dim + e->roots[u].offset);
    }
  }
  const int col = vars_[P.var].col;
  e->g.resize(dim);
  e->diag.resize(dim);
  for (int i = 0; i < dim; ++i) {
    e->g[i] = g_[col + i];
    e->diag[i] = diag_[col + i];
    e->prior[i] = P.prior[i];
  }
  e->damping = P.damping;
  // Each new row [J_p | J_c | -r] is rotated into R's rows; what is left of it
  // lies on the roots alone and joins L.
  int rows = 0;
  for (int id : P.pending) rows += factors_[id].k;
  e->leftover_rows = rows;
  e->L.assign(static_cast<size_t>(rows) * (width + 1), 0.0);
  e->row.resize(stride + 1);
  int next = 0;
  for (int id : P.pending) {
    const FactorRows& f = factors_[id];
    const double* r = f.data;
    const double* Jp = f.data + f.block[f.point_slot];
    for (int t = 0; t < f.k; ++t) {
      double* w = e->row.data();
      std::fill(w, w + stride + 1, 0.0);
      for (int i = 0; i < dim; ++i) {
        w[i] = Jp[t * dim + i];
        e->g[i] += w[i] * r[t];
        e->diag[i] += w[i] * w[i];
      }
      for (size_t s = 0; s < f.vars.size(); ++s) {
        if (static_cast<int>(s) == f.point_slot) continue;
        RootRef key;
        key.root_col = vars_[f.vars[s]].root_col;
        const RootRef& ref = *std::lower_bound(e->roots.begin(), e->roots.end(), key, by_column);
        const double* J = f.data + f.block[s] + t * ref.dim;
        for (int x = 0; x < ref.dim; ++x) w[dim + ref.offset + x] += J[x];
      }
      w[stride] = -r[t];
      for (int i = 0; i < dim; ++i) {
        const double b = w[i];
        if (b == 0.0) continue;
        double* Ri = e->R.data() + i * stride;
        const double a = Ri[i];
        const double h = std::hypot(a, b);
        const double c = a / h, sn = b / h;
        for (int j = i; j < stride; ++j) {
          const double x = Ri[j], y = w[j];
          Ri[j] = c * x + sn * y;
          w[j] = -sn * x + c * y;
        }
        const double x = e->d[i], y = w[stride];
        e->d[i] = c * x + sn * y;
        w[stride] = -sn * x + c * y;
      }
      std::copy_n(w + dim, width + 1, e->L.data() + static_cast<size_t>(next++) * (width + 1));
    }
  }
  // The same pivot test as a full elimination, against the new column norms.
  for (int i = 0; i < dim; ++i) {
    const double scale = e->diag[i] + e->prior[i] + e->damping;
    const double l = e->R[i * stride + i];
    if (!(l > 0.0) || !std::isfinite(l) || !(l * l > kSingularPivot * kSingularPivot * scale)) return false;
  }
  e->givens = true;
  e->ok = true;
  return true;
}

void SchurSquareRootFactor::ScatterFolded(int p, const Elimination& e, int part, int parts) {
  const int ld = static_cast<int>(S_.rows());
  const int lw = e.width + 1;
  const int n = static_cast<int>(e.roots.size());
  for (int ia = 0; ia < n; ++ia) {
    const RootRef& a = e.roots[ia];
    if (a.root % parts == part) {
      for (int x = 0; x < a.dim; ++x) {
        double s = 0.0;
        for (int t = 0; t < e.leftover_rows; ++t) s += e.L[t * lw + a.offset + x] * e.L[t * lw + e.width];
        w_[a.root_col + x] -= s;
      }
    }
    for (int ib = 0; ib <= ia; ++ib) {
      const RootRef& b = e.roots[ib];
      if (b.root % parts != part) continue;
      AddOuterBlock(S_.data(), ld, a.root_col, b.root_col, e.L.data() + a.offset, lw, e.L.data() + b.offset, lw,
                    e.leftover_rows, a.dim, b.dim, 1.0);
    }
  }
  // The new factors' own J_c^T J_c (FoldRootRows added it; the point's
  // change cancels it) and their -J_c^T r.
  for (int id : points_[p].pending) {
    const FactorRows& f = factors_[id];
    const double* r = f.data;
    const int slots = static_cast<int>(f.vars.size());
    for (int sa = 0; sa < slots; ++sa) {
      if (sa == f.point_slot) continue;
      const Variable& va = vars_[f.vars[sa]];
      const double* Ja = f.data + f.block[sa];
      if (va.root % parts == part) {
        for (int x = 0; x < va.dim; ++x) {
          double s = 0.0;
          for (int t = 0; t < f.k; ++t) s += Ja[t * va.dim + x] * r[t];
          w_[va.root_col + x] -= s;
        }
      }
      for (int sb = 0; sb < slots; ++sb) {
        if (sb == f.point_slot) continue;
        const Variable& vb = vars_[f.vars[sb]];
        if (vb.root_col > va.root_col || vb.root % parts != part) continue;
        AddOuterBlock(S_.data(), ld, va.root_col, vb.root_col, Ja, va.dim, f.data + f.block[sb], vb.dim, f.k, va.dim,
                      vb.dim, -1.0);
      }
    }
  }
}

void SchurSquareRootFactor::ScatterPoint(const RootRef* roots, int num_roots, int width, int dim, const double* R,
                                         const double* d, double sign, int part, int parts) {
  const int stride = dim + width;
  const int ld = static_cast<int>(S_.rows());
  const double* Rc = R + dim;
  for (int ia = 0; ia < num_roots; ++ia) {
    const RootRef& a = roots[ia];
    if (a.root % parts == part) {
      for (int x = 0; x < a.dim; ++x) {
        double s = 0.0;
        for (int i = 0; i < dim; ++i) s += Rc[i * stride + a.offset + x] * d[i];
        w_[a.root_col + x] += sign * s;
      }
    }
    for (int ib = 0; ib <= ia; ++ib) {
      const RootRef& b = roots[ib];
      if (b.root % parts != part) continue;
      AddOuterBlock(S_.data(), ld, a.root_col, b.root_col, Rc + a.offset, stride, Rc + b.offset, stride, dim, a.dim,
                    b.dim, -sign);
    }
  }
}

void SchurSquareRootFactor::Store(int p, const Elimination& e) {
  Point& P = points_[p];
  const int dim = P.dim;
  const int size = dim * (dim + e.width) + dim;
  const int num_roots = static_cast<int>(e.roots.size());
  if (P.block == nullptr || size > P.capacity || num_roots > P.ref_capacity) {
    if (P.block != nullptr) {
      blocks_.Free(P.block, P.capacity);
      refs_.Free(P.refs, P.ref_capacity);
    }
    // Room for two more cameras: a point's later views usually arrive one
    // at a time, and each would otherwise move its block.
    int max_root_dim = 1;
    for (const RootRef& r : e.roots) max_root_dim = std::max(max_root_dim, r.dim);
    P.capacity = size + 2 * dim * max_root_dim;
    P.ref_capacity = num_roots + 2;
    P.block = blocks_.Allocate(P.capacity);
    P.refs = refs_.Allocate(P.ref_capacity);
  }
  std::copy(e.R.begin(), e.R.end(), P.block);
  std::copy(e.d.begin(), e.d.end(), P.block + size - dim);
  std::copy(e.roots.begin(), e.roots.end(), P.refs);
  P.width = e.width;
  P.num_roots = num_roots;
}

Status SchurSquareRootFactor::Factorize(SchurFactorizeStats* stats) {
  SchurFactorizeStats local;
  SchurFactorizeStats& st = stats != nullptr ? *stats : local;
  st = SchurFactorizeStats();
  Timer t_eliminate;
  const int threads = std::max(1, options_.num_threads);
  const int parts = std::max(1, std::min(threads, static_cast<int>(root_vars_.size())));
  st.factors_folded = static_cast<int>(queued_.size());
  const bool rebuild = rebuild_ || !factored_ ||
                       static_cast<double>(dirty_points_.size()) > options_.rebuild_fraction * points_.size();
  if (rebuild) {
    st.rebuilt = true;
    S_.topLeftCorner(n_root_, n_root_).setZero();
    w_.head(n_root_).setZero();
    for (int v : root_vars_) {
      g_.segment(vars_[v].col, vars_[v].dim).setZero();
      diag_.segment(vars_[v].col, vars_[v].dim).setZero();
    }
    ParallelFor(parts, parts, [&](int begin, int end, int) {
      for (int part = begin; part < end; ++part) {
        for (int f = 0; f < num_factors(); ++f) FoldRootRows(f, 1.0, part, parts);
      }
    });
    dirty_points_.clear();
    for (int p = 0; p < num_points(); ++p) {
      points_[p].in_root = false;
      points_[p].block = nullptr;
      points_[p].refs = nullptr;
      points_[p].capacity = points_[p].ref_capacity = 0;
      points_[p].pending.clear();
      points_[p].replaced = false;
      point_dirty_[p] = 1;
      dirty_points_.push_back(p);
    }
    // The arenas are refilled in point order.
    blocks_.Clear();
    refs_.Clear();
    root_dirty_from_ = 0;
  } else {
    ParallelFor(parts, parts, [&](int begin, int end, int) {
      for (int part = begin; part < end; ++part) {
        for (int f : queued_) FoldRootRows(f, 1.0, part, parts);
      }
    });
  }
  for (int f : queued_) factor_queued_[f] = 0;
  queued_.clear();

  // Eliminate every dirty point into a new block, then replace its old
  // contribution to S and w by the new one.
  std::sort(dirty_points_.begin(), dirty_points_.end());
  const int np = static_cast<int>(dirty_points_.size());
  if (static_cast<int>(fresh_.size()) < np) fresh_.resize(np);
  std::vector<Elimination>& fresh = fresh_;
  // A point that only gained factors takes them by Givens rotations; one
  // whose factors were relinearized (or that has no block yet) is
  // eliminated again from all of its factors.
  ParallelFor(np, threads, [&](int begin, int end, int) {
    for (int i = begin; i < end; ++i) {
      const int p = dirty_points_[i];
      const Point& P = points_[p];
      if (!rebuild && P.in_root && !P.replaced && !P.pending.empty() && FoldPointRows(p, &fresh[i])) continue;
      EliminatePoint(p, &fresh[i]);
    }
  });
  for (int i = 0; i < np; ++i) {
    if (fresh[i].ok) continue;
    const Point& P = points_[dirty_points_[i]];
    std::ostringstream os;
    os << "variable " << P.var << " (an eliminated point, " << P.factors.size()
       << " factors): its block of J^T J is not positive definite";
    if (options_.damp_on_failure) os << " even with damping";
    failed_variable_ = P.var;
    factored_ = false;
    rebuild_ = true;
    return Status::Numerical(os.str());
  }
  for (int i = 0; i < np; ++i) {
    const Point& P = points_[dirty_points_[i]];
    for (const RootRef& r : fresh[i].roots) root_dirty_from_ = std::min(root_dirty_from_, r.root_col);
    if (P.in_root) {
      for (int a = 0; a < P.num_roots; ++a) root_dirty_from_ = std::min(root_dirty_from_, RefsOf(P)[a].root_col);
    }
  }
  ParallelFor(parts, parts, [&](int begin, int end, int) {
    for (int part = begin; part < end; ++part) {
      for (int i = 0; i < np; ++i) {
        const Point& P = points_[dirty_points_[i]];
        const Elimination& e = fresh[i];
        if (e.givens) {
          ScatterFolded(dirty_points_[i], e, part, parts);
          continue;
        }
        if (P.in_root) {
          const double* B = BlockOf(P);
          ScatterPoint(RefsOf(P), P.num_roots, P.width, P.dim, B, B + P.dim * (P.dim + P.width), -1.0, part, parts);
        }
        ScatterPoint(e.roots.data(), static_cast<int>(e.roots.size()), e.width, P.dim, e.R.data(), e.d.data(), 1.0,
                     part, parts);
      }
    }
  });
  int damped_points = 0;
  for (int i = 0; i < np; ++i) {
    Point& P = points_[dirty_points_[i]];
    const Elimination& e = fresh[i];
    Store(dirty_points_[i], e);
    P.damping = e.damping;
    P.in_root = true;
    P.pending.clear();
    P.replaced = false;
    point_dirty_[dirty_points_[i]] = 0;
    const int col = vars_[P.var].col;
    for (int x = 0; x < P.dim; ++x) {
      P.prior[x] = e.prior[x];
      g_[col + x] = e.g[x];
      diag_[col + x] = e.diag[x];
      colsq_[col + x] = e.diag[x] + P.prior[x] + P.damping;
    }
    if (P.damping > 0.0) ++damped_points;
  }
  st.points_eliminated = np;
  for (int i = 0; i < np; ++i) st.points_folded += fresh[i].givens ? 1 : 0;
  dirty_points_.clear();
  if (damped_points > 0) {
    st.damped = true;
    st.message = std::to_string(damped_points) + " point blocks not positive definite: damped";
  }
  st.eliminate_time_s = t_eliminate.ElapsedSeconds();

  Timer t_root;
  Status status = FactorRoot(&st);
  st.root_time_s = t_root.ElapsedSeconds();
  if (!status.ok()) {
    factored_ = false;
    rebuild_ = true;
    return status;
  }
  ComputeD();
  st.root_size = n_root_;
  factored_ = true;
  rebuild_ = false;
  root_dirty_from_ = n_root_;
  return Status::Ok();
}

Status SchurSquareRootFactor::FactorRoot(SchurFactorizeStats* stats) {
  const int n = n_root_;
  std::vector<double> D(n);  // regularization per root column (without damping).
  std::vector<int> var_of(n);
  for (int v : root_vars_) {
    for (int x = 0; x < vars_[v].dim; ++x) {
      D[vars_[v].root_col + x] = options_.regularization * diag_[vars_[v].col + x];
      var_of[vars_[v].root_col + x] = v;
    }
  }
  int k = std::min(root_dirty_from_, n);
  if (!factored_ || root_damping_ > 0.0) k = 0;  // damping is retried from zero at every factorization.
  root_damping_ = 0.0;
  for (double mu = 0.0;;) {
    const int m = n - k;
    stats->root_refactored = m;
    if (m == 0) return Status::Ok();
    Eigen::Ref<Eigen::MatrixXd> A = L_.block(k, k, m, m);
    A.triangularView<Eigen::Lower>() = S_.block(k, k, m, m);
    for (int i = 0; i < m; ++i) A(i, i) += D[k + i] + root_damping_;
    if (k > 0) A.selfadjointView<Eigen::Lower>().rankUpdate(L_.block(k, 0, m, k), -1.0);
    Eigen::LLT<Eigen::Ref<Eigen::MatrixXd>, Eigen::Lower> llt(A);
    int bad = -1;
    if (llt.info() != Eigen::Success) {
      bad = k;
    } else {
      for (int i = k; i < n && bad < 0; ++i) {
        const double scale = diag_[vars_[var_of[i]].col + (i - vars_[var_of[i]].root_col)] + D[i] + root_damping_;
        const double l = L_(i, i);
        if (!(l * l > kSingularPivot * kSingularPivot * scale) || !std::isfinite(l)) bad = i;
      }
    }
    if (bad < 0) return Status::Ok();
    std::ostringstream os;
    os << "the reduced camera system is not positive definite (at variable " << var_of[bad]
       << "): rank-deficient Jacobian";
    if (!options_.damp_on_failure) {
      failed_variable_ = var_of[bad];
      return Status::Numerical(os.str());
    }
    mu = mu == 0.0 ? options_.damping_start : mu * 100.0;
    if (mu > options_.damping_max) {
      failed_variable_ = var_of[bad];
      return Status::Numerical(os.str() + " even with damping");
    }
    double max_diag = 1.0;
    for (int i = 0; i < n; ++i) max_diag = std::max(max_diag, S_(i, i) + D[i]);
    root_damping_ = mu * max_diag;
    k = 0;
    stats->damped = true;
    std::ostringstream msg;
    msg << "reduced camera system not positive definite; damped with mu = " << mu << " max diag";
    stats->message = stats->message.empty() ? msg.str() : stats->message + "; " + msg.str();
  }
}

void SchurSquareRootFactor::ComputeD() {
  d_.resize(point_rows_ + n_root_);
  for (const Point& P : points_) {
    const double* dp = P.in_root ? BlockOf(P) + P.dim * (P.dim + P.width) : nullptr;
    for (int x = 0; x < P.dim; ++x) d_[P.row + x] = dp != nullptr ? dp[x] : 0.0;
  }
  Eigen::VectorXd v(n_root_);
  for (int var : root_vars_) {
    const Variable& rv = vars_[var];
    for (int x = 0; x < rv.dim; ++x) {
      v[rv.root_col + x] = -g_[rv.col + x] - w_[rv.root_col + x];
      colsq_[rv.col + x] = diag_[rv.col + x] * (1.0 + options_.regularization) + root_damping_;
    }
  }
  if (n_root_ > 0) L_.topLeftCorner(n_root_, n_root_).triangularView<Eigen::Lower>().solveInPlace(v);
  d_.tail(n_root_) = v;
}

Eigen::VectorXd SchurSquareRootFactor::Damping() const {
  Eigen::VectorXd D(n_cols_);
  for (const Variable& v : vars_) {
    for (int x = 0; x < v.dim; ++x) {
      D[v.col + x] = v.point >= 0 ? points_[v.point].prior[x] + points_[v.point].damping
                                  : options_.regularization * diag_[v.col + x] + root_damping_;
    }
  }
  return D;
}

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
  if (Rv != nullptr) {
    RISE_CHECK(v != nullptr && v->size() == n_cols_) << "R v needs v of " << n_cols_;
    Rv->resize(point_rows_ + n_root_);
    vc.resize(n_root_);
    for (int var : root_vars_) {
      const Variable& rv = vars_[var];
      vc.segment(rv.root_col, rv.dim) = v->segment(rv.col, rv.dim);
    }
    if (n_root_ > 0) {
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
        for (int i = 0; i < dim; ++i) rhs[i] = dp[i];
        for (int a = 0; a < P.num_roots; ++a) {
          if (dim == 3 && refs[a].dim == 9) {
            AccumulateRows<9>(B + dim + refs[a].offset, stride, 3, hc.data() + refs[a].root_col, -1.0, rhs);
          } else {
            AccumulateBlock(B + dim + refs[a].offset, stride, dim, refs[a].dim, hc.data() + refs[a].root_col, -1.0, rhs);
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
        for (int i = 0; i < dim; ++i) {
          const double* row = B + i * stride;
          double s = 0.0;
          for (int j = i; j < dim; ++j) s += row[j] * x[j];
          o[i] = s;
        }
        for (int a = 0; a < P.num_roots; ++a) {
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

Eigen::VectorXd SchurSquareRootFactor::Multiply(const Eigen::VectorXd& v) const {
  Eigen::VectorXd out;
  PointPass(&v, nullptr, &out);
  return out;
}

double SchurSquareRootFactor::DiagonalRatio() const {
  if (!factored_) return n_cols_ == 0 ? 1.0 : 0.0;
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
      if (!factored_ || L_(rv.root_col + x, rv.root_col + x) == 0.0) note(rv.col + x);
    }
  }
  return first;
}

long long SchurSquareRootFactor::nonzeros() const {
  long long nnz = static_cast<long long>(n_root_) * (n_root_ + 1) / 2;
  for (const Point& P : points_) nnz += static_cast<long long>(P.dim) * (P.dim + 1) / 2 + static_cast<long long>(P.dim) * P.width;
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
