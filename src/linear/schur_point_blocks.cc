// SPDX-License-Identifier: BSD-3-Clause
// SchurSquareRootFactor's point blocks: eliminating a point from all of its
// factors, folding new rows into its block by Givens rotations, their
// updates of the root, and the arenas that hold the blocks.
#include <algorithm>
#include <cmath>

#include "rise/linear/schur_square_root_factor.h"

#include "schur_kernels.h"

namespace rise {
namespace {

// Root columns from which ScatterRows goes block row by block row. Chosen,
// not tuned: there S's lower triangle (256 KB) is a quarter of a core's 1 MB
// L2 on this VM, and dubrovnik-16 (144 columns) was slower by rows.
constexpr int kMinRowOrderRoot = 256;

}  // namespace

using internal::AccumulateCoupling;
using internal::AddOuterBlock;
using internal::kSingularPivot;

void SchurSquareRootFactor::AddRoots(const std::vector<int>& factor_ids, Elimination* e) const {
  for (int id : factor_ids) {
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
  std::sort(e->roots.begin(), e->roots.end(), ByRootColumn);
  e->roots.erase(
      std::unique(e->roots.begin(), e->roots.end(), [](const RootRef& a, const RootRef& b) { return a.var == b.var; }),
      e->roots.end());
  e->width = 0;
  for (RootRef& r : e->roots) {
    r.offset = e->width;
    e->width += r.dim;
  }
}

void SchurSquareRootFactor::EliminatePoint(int p, Elimination* e) const {
  const Point& P = points_[p];
  const int dim = P.dim;
  e->roots.clear();
  AddRoots(P.factors, e);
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
      const RootRef& ref = *std::lower_bound(e->roots.begin(), e->roots.end(), key, ByRootColumn);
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
  // A point whose factors were all removed: C = 0, held by a unit block.
  e->damping = P.factors.empty() ? 1.0 : 0.0;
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
  AddRoots(P.pending, e);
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
      std::copy_n(B + i * old_stride + dim + old_refs[a].offset,
                  old_refs[a].dim,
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
        const RootRef& ref = *std::lower_bound(e->roots.begin(), e->roots.end(), key, ByRootColumn);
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

void SchurSquareRootFactor::ScatterFoldedRhs(int p, const Elimination& e) {
  const int lw = e.width + 1;
  const int n = static_cast<int>(e.roots.size());
  for (int ia = 0; ia < n; ++ia) {
    const RootRef& a = e.roots[ia];
    for (int x = 0; x < a.dim; ++x) {
      double s = 0.0;
      for (int t = 0; t < e.leftover_rows; ++t) s += e.L[t * lw + a.offset + x] * e.L[t * lw + e.width];
      w_[a.root_col + x] -= s;
    }
  }
  // The new factors' -J_c^T r: FoldRootRows added their J_c^T r to g_, and
  // the point's change takes it away from the root's right-hand side.
  for (int id : points_[p].pending) {
    const FactorRows& f = factors_[id];
    const double* r = f.data;
    const int slots = static_cast<int>(f.vars.size());
    for (int sa = 0; sa < slots; ++sa) {
      if (sa == f.point_slot) continue;
      const Variable& va = vars_[f.vars[sa]];
      const double* Ja = f.data + f.block[sa];
      for (int x = 0; x < va.dim; ++x) {
        double s = 0.0;
        for (int t = 0; t < f.k; ++t) s += Ja[t * va.dim + x] * r[t];
        w_[va.root_col + x] -= s;
      }
    }
  }
}

void SchurSquareRootFactor::ScatterPointRhs(const RootRef* roots, int num_roots, int width, int dim, const double* R,
                                            const double* d, double sign) {
  const int stride = dim + width;
  const double* Rc = R + dim;
  for (int ia = 0; ia < num_roots; ++ia) {
    const RootRef& a = roots[ia];
    for (int x = 0; x < a.dim; ++x) {
      double s = 0.0;
      for (int i = 0; i < dim; ++i) s += Rc[i * stride + a.offset + x] * d[i];
      w_[a.root_col + x] += sign * s;
    }
  }
}

void SchurSquareRootFactor::ScatterRows(const std::vector<Elimination>& fresh, int np) {
  // Every update of S that point i makes, in the order the blocks must sum:
  // a full elimination's old block leaves before its new one enters.
  auto for_each_update = [&](int i, auto&& visit) {
    const Point& P = points_[dirty_points_[i]];
    const Elimination& e = fresh[i];
    if (!e.givens && P.in_root) {
      for (int a = 0; a < P.num_roots; ++a) visit(RefsOf(P)[a].root, RowUpdate{i, kOldBlock, a});
    }
    const int kind = e.givens ? kFoldedRows : kNewBlock;
    for (int a = 0; a < static_cast<int>(e.roots.size()); ++a) visit(e.roots[a].root, RowUpdate{i, kind, a});
  };
  if (n_root_ < kMinRowOrderRoot) {
    // S stays in cache in any order, and point order reads each
    // elimination once (dubrovnik-16's 144 columns were 4-6% slower by rows).
    for (int i = 0; i < np; ++i) for_each_update(i, [&](int, const RowUpdate& u) { ScatterUpdate(fresh, u); });
    return;
  }
  row_updates_.resize(root_vars_.size());
  for (std::vector<RowUpdate>& list : row_updates_) list.clear();
  for (int i = 0; i < np; ++i) {
    for_each_update(i, [&](int root, const RowUpdate& u) { row_updates_[root].push_back(u); });
  }
  // On one thread. Rows split over two threads (each row owned by one) took
  // a full relinearization's scatter from 10.5-11.1 to 7.7-8.1 ms on
  // ladybug-73, but the feeds as a whole were slower on this VM: ladybug-73
  // 0.552-0.568 s against 0.434-0.441, dubrovnik-16 0.621-0.640 against
  // 0.372-0.380 (three and four alternated runs).
  for (const std::vector<RowUpdate>& list : row_updates_) {
    for (const RowUpdate& u : list) ScatterUpdate(fresh, u);
  }
}

void SchurSquareRootFactor::ScatterUpdate(const std::vector<Elimination>& fresh, const RowUpdate& u) {
  const Point& P = points_[dirty_points_[u.i]];
  const Elimination& e = fresh[u.i];
  // S += c * sum_t A_t^T B_t over the rows of: L (folded, S += L^T L),
  // the old R_pc (S += R_pc^T R_pc) or the new one (S -= R_pc^T R_pc).
  const RootRef* roots = e.roots.data();
  const double* rows = e.L.data();
  int stride = e.width + 1, k = e.leftover_rows;
  double c = 1.0;
  if (u.kind == kOldBlock) {
    roots = RefsOf(P);
    rows = BlockOf(P) + P.dim;
    stride = P.dim + P.width;
    k = P.dim;
  } else if (u.kind == kNewBlock) {
    rows = e.R.data() + P.dim;
    stride = P.dim + e.width;
    k = P.dim;
    c = -1.0;
  }
  const RootRef& a = roots[u.index];
  for (int ib = 0; ib <= u.index; ++ib) {
    const RootRef& b = roots[ib];
    AddOuterBlock(SBlock(a.root, b.root_col), a.dim, 0, 0, rows + a.offset, stride, rows + b.offset, stride, k,
                  a.dim, b.dim, c);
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

}  // namespace rise
