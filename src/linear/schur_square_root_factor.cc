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

#include "schur_kernels.h"

namespace rise {
using internal::AddOuterBlock;
using internal::kSingularPivot;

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

namespace {

// Row boundaries that split the lower triangle of an n x n block into
// `parts` pieces of equal area (row i holds i + 1 entries).
int TriangleSplit(int n, int part, int parts) {
  return static_cast<int>(std::lround(n * std::sqrt(static_cast<double>(part) / parts)));
}

}  // namespace

bool ParallelLowerCholesky(Eigen::Ref<Eigen::MatrixXd> A, int threads) {
  constexpr int kPanel = 96;
  const int n = static_cast<int>(A.rows());
  for (int k = 0; k < n; k += kPanel) {
    const int b = std::min(kPanel, n - k), r = n - k - b;
    Eigen::Ref<Eigen::MatrixXd> A11 = A.block(k, k, b, b);
    Eigen::LLT<Eigen::Ref<Eigen::MatrixXd>, Eigen::Lower> llt(A11);
    if (llt.info() != Eigen::Success) return false;
    if (r == 0) break;
    ParallelFor(r, threads, [&](int begin, int end, int) {
      Eigen::Ref<Eigen::MatrixXd> A21 = A.block(k + b + begin, k, end - begin, b);
      A11.triangularView<Eigen::Lower>().transpose().solveInPlace<Eigen::OnTheRight>(A21);
    });
    // A22 -= A21 A21^T, by row blocks of equal area.
    const int parts = std::max(1, threads);
    ParallelFor(parts, parts, [&](int begin, int end, int) {
      for (int part = begin; part < end; ++part) {
        const int i0 = TriangleSplit(r, part, parts), i1 = TriangleSplit(r, part + 1, parts);
        if (i1 <= i0) continue;
        const auto rows = A.block(k + b + i0, k, i1 - i0, b);
        if (i0 > 0) {
          A.block(k + b + i0, k + b, i1 - i0, i0).noalias() -= rows * A.block(k + b, k, i0, b).transpose();
        }
        A.block(k + b + i0, k + b + i0, i1 - i0, i1 - i0).selfadjointView<Eigen::Lower>().rankUpdate(rows, -1.0);
      }
    });
  }
  return true;
}

}  // namespace internal

namespace {

// Doubles (one cache line) between a column of S or L and the next beyond
// their capacity.
constexpr int kRootPadding = 8;

// Roots smaller than this are factored by Eigen's LLT on the calling thread
// (at 657 columns the parallel factorization took 3.4 ms against 4.9 ms).
constexpr int kMinParallelRoot = 256;

}  // namespace

SchurSquareRootFactor::SchurSquareRootFactor(const SchurFactorOptions& options) : options_(options) {}

int SchurSquareRootFactor::AddVariable(int dim, bool eliminated) { return AddVariables({{dim, eliminated}}); }

int SchurSquareRootFactor::AddVariables(const std::vector<std::pair<int, bool>>& variables) {
  const int first = num_variables();
  const int old = static_cast<int>(g_.size());
  for (const auto& [dim, eliminated] : variables) AppendVariable(dim, eliminated);
  // Eigen's conservativeResize reallocates at every call: once per batch.
  g_.conservativeResize(n_cols_);
  diag_.conservativeResize(n_cols_);
  g_.tail(n_cols_ - old).setZero();
  diag_.tail(n_cols_ - old).setZero();
  colsq_.resize(n_cols_, 0.0);
  return first;
}

void SchurSquareRootFactor::AppendVariable(int dim, bool eliminated) {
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
    // Its block row of S: dim rows, every column up to its own last.
    BlockRow row;
    row.offset = S_.size();
    row.dim = dim;
    row.root_col = n_root_;
    rows_of_.push_back(row);
    S_.resize(S_.size() + static_cast<std::size_t>(dim) * (n_root_ + dim), 0.0);
    root_of_col_.insert(root_of_col_.end(), dim, v.root);
    root_dirty_from_ = std::min(root_dirty_from_, n_root_);
    GrowRoot(n_root_ + dim);
  }
  vars_.push_back(v);
}

void SchurSquareRootFactor::GrowRoot(int new_size) {
  if (new_size > L_.cols()) {
    // Capacity doubles: a camera at a time must not copy the factor each time.
    const int capacity = std::max({new_size, 2 * static_cast<int>(L_.cols()), 64});
    // A leading dimension of a power of two puts every column of a 9 x 9
    // block in the same cache sets; one cache line more keeps them apart.
    const int ld = capacity + kRootPadding;
    // Left unset beyond the leading block's lower triangle, which is all that
    // is read: zeroing 8.5 MB at once (ladybug-73's 1024 columns) cost a
    // page fault per page on this VM.
    Eigen::MatrixXd L(ld, capacity);
    L.topLeftCorner(n_root_, n_root_).triangularView<Eigen::Lower>() =
        L_.topLeftCorner(n_root_, n_root_).triangularView<Eigen::Lower>();
    L_.swap(L);
  }
  // The new rows start at zero: a refactorization from column k keeps the
  // rows below k of the columns before it, and a new camera that shares no
  // point with column j < k has zero there.
  L_.block(n_root_, 0, new_size - n_root_, new_size).setZero();
  w_.conservativeResize(L_.cols());
  w_.segment(n_root_, new_size - n_root_).setZero();
  n_root_ = new_size;
}

void SchurSquareRootFactor::set_regularization(double regularization) {
  RISE_CHECK(regularization >= 0.0) << regularization;
  options_.regularization = regularization;
  rebuild_ = true;
}

Status SchurSquareRootFactor::SetFactor(
    int id, int k, const std::vector<int>& vars, const double* r, const double* const* jacobians) {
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
    RISE_CHECK(!factors_[id].removed) << "factor " << id << " was removed";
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

void SchurSquareRootFactor::RemoveFactor(int id) {
  RISE_CHECK(id >= 0 && id < num_factors()) << "factor " << id << " of " << num_factors();
  FactorRows& f = factors_[id];
  if (f.removed) return;
  // Rows already in S leave it now; queued ones have not entered yet.
  if (!rebuild_ && !factor_queued_[id]) FoldRootRows(id, -1.0, 0, 1);
  int size = f.k;
  for (int v : f.vars) size += f.k * vars_[v].dim;
  std::fill_n(f.data, size, 0.0);
  f.removed = true;
  for (int v : f.vars) {
    if (vars_[v].point < 0) root_dirty_from_ = std::min(root_dirty_from_, vars_[v].root_col);
  }
  if (f.point >= 0) {
    Point& P = points_[f.point];
    P.factors.erase(std::remove(P.factors.begin(), P.factors.end(), id), P.factors.end());
    P.pending.erase(std::remove(P.pending.begin(), P.pending.end(), id), P.pending.end());
    P.replaced = true;
    if (!point_dirty_[f.point]) {
      point_dirty_[f.point] = 1;
      dirty_points_.push_back(f.point);
    }
  }
}

void SchurSquareRootFactor::FoldRootRows(int id, double sign, int part, int parts, bool with_S) {
  const FactorRows& f = factors_[id];
  if (f.removed) return;
  const double* r = f.data;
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
    for (int b = 0; b < slots && with_S; ++b) {
      if (b == f.point_slot) continue;
      const Variable& vb = vars_[f.vars[b]];
      // The lower triangle: each pair of distinct variables once; a variable
      // in two slots gets both orientations of its cross term.
      if (vb.root_col > va.root_col || vb.root % parts != part) continue;
      AddOuterBlock(
          SBlock(va.root, vb.root_col), va.dim, 0, 0, Ja, va.dim, f.data + f.block[b], vb.dim, f.k, va.dim, vb.dim, sign);
    }
  }
}

Status SchurSquareRootFactor::Factorize(SchurFactorizeStats* stats, bool factor_root) {
  SchurFactorizeStats local;
  SchurFactorizeStats& st = stats != nullptr ? *stats : local;
  st = SchurFactorizeStats();
  Timer t_eliminate;
  const int threads = std::max(1, options_.num_threads);
  const int parts = std::max(1, std::min(threads, static_cast<int>(root_vars_.size())));
  st.factors_folded = static_cast<int>(queued_.size());
  const bool rebuild =
      rebuild_ || !factored_ || static_cast<double>(dirty_points_.size()) > options_.rebuild_fraction * points_.size();
  if (rebuild) {
    st.rebuilt = true;
    std::fill(S_.begin(), S_.end(), 0.0);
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
  }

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
  // The new rows of a point folded by Givens rotations change S by L^T L
  // alone (ScatterRows): their own J_c^T J_c is what the point's change
  // takes away, so it enters neither. They add to g_ and diag_ only.
  for (int i = 0; i < np; ++i) {
    if (fresh[i].givens) point_dirty_[dirty_points_[i]] = kFolded;
  }
  if (!rebuild) {
    ParallelFor(parts, parts, [&](int begin, int end, int) {
      for (int part = begin; part < end; ++part) {
        for (int f : queued_) {
          const int p = factors_[f].point;
          FoldRootRows(f, 1.0, part, parts, /*with_S=*/p < 0 || point_dirty_[p] != kFolded);
        }
      }
    });
  }
  for (int f : queued_) factor_queued_[f] = 0;
  queued_.clear();
  for (int i = 0; i < np; ++i) {
    const Point& P = points_[dirty_points_[i]];
    for (const RootRef& r : fresh[i].roots) root_dirty_from_ = std::min(root_dirty_from_, r.root_col);
    if (P.in_root) {
      for (int a = 0; a < P.num_roots; ++a) root_dirty_from_ = std::min(root_dirty_from_, RefsOf(P)[a].root_col);
    }
  }
  // w_ point by point, then S block row by block row (ScatterRows).
  for (int i = 0; i < np; ++i) {
    const Point& P = points_[dirty_points_[i]];
    const Elimination& e = fresh[i];
    if (e.givens) {
      ScatterFoldedRhs(dirty_points_[i], e);
      continue;
    }
    if (P.in_root) {
      const double* B = BlockOf(P);
      ScatterPointRhs(RefsOf(P), P.num_roots, P.width, P.dim, B, B + P.dim * (P.dim + P.width), -1.0);
    }
    ScatterPointRhs(e.roots.data(), static_cast<int>(e.roots.size()), e.width, P.dim, e.R.data(), e.d.data(), 1.0);
  }
  ScatterRows(fresh, np);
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
    if (P.damping > 0.0 && !P.factors.empty()) ++damped_points;  // a held point is not damped.
  }
  st.points_eliminated = np;
  for (int i = 0; i < np; ++i) st.points_folded += fresh[i].givens ? 1 : 0;
  dirty_points_.clear();
  if (damped_points > 0) {
    st.damped = true;
    st.message = std::to_string(damped_points) + " point blocks not positive definite: damped";
  }
  st.eliminate_time_s = t_eliminate.ElapsedSeconds();

  st.root_size = n_root_;
  if (!factor_root) {
    // The columns' norms need no factor: |R e_j|^2 = (J^T J + D)_jj.
    for (int var : root_vars_) {
      const Variable& rv = vars_[var];
      for (int x = 0; x < rv.dim; ++x) {
        colsq_[rv.col + x] = diag_[rv.col + x] * (1.0 + options_.regularization) + root_damping_;
      }
    }
    factored_ = true;
    root_current_ = false;
    rebuild_ = false;
    return Status::Ok();
  }
  Timer t_root;
  Status status = FactorRoot(&st);
  st.root_time_s = t_root.ElapsedSeconds();
  if (!status.ok()) {
    factored_ = false;
    rebuild_ = true;
    return status;
  }
  ComputeD();
  factored_ = true;
  root_current_ = true;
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
    // The lower triangle of S from row and column k, block row by block row.
    for (const BlockRow& row : rows_of_) {
      if (row.root_col + row.dim <= k) continue;
      const int last = row.root_col + row.dim;
      for (int j = k; j < last; ++j) {
        const double* col = S_.data() + row.offset + static_cast<std::size_t>(j) * row.dim;
        for (int x = std::max(0, j - row.root_col); x < row.dim; ++x) {
          if (row.root_col + x >= k) A(row.root_col + x - k, j - k) = col[x];
        }
      }
    }
    for (int i = 0; i < m; ++i) A(i, i) += D[k + i] + root_damping_;
    if (k > 0) A.selfadjointView<Eigen::Lower>().rankUpdate(L_.block(k, 0, m, k), -1.0);
    bool factored = false;
    if (m >= kMinParallelRoot && options_.num_threads > 1) {
      factored = internal::ParallelLowerCholesky(A, options_.num_threads);
    } else {
      Eigen::LLT<Eigen::Ref<Eigen::MatrixXd>, Eigen::Lower> llt(A);
      factored = llt.info() == Eigen::Success;
    }
    int bad = -1;
    if (!factored) {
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
    for (int i = 0; i < n; ++i) max_diag = std::max(max_diag, SAt(i, i) + D[i]);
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

}  // namespace rise
