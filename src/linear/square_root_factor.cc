// SPDX-License-Identifier: BSD-3-Clause
#include "rise/linear/square_root_factor.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "rise/core/check.h"

namespace rise {
namespace {

// sum_k values[k] x[cols[k]] over k in [begin, size): the inner loop of every
// solve and product on R, one definition so that Solve() and SolveChanged()
// with tolerance 0 agree bit for bit. Four partial sums keep consecutive
// gathers from waiting on each other's addition; on sphere2500 the pass is
// bound by reading the rows, so that gained little (the prefetch below is
// what paid).
inline double RowDot(const SparseRow& row, size_t begin, const double* x) {
  const int* cols = row.cols.data();
  const double* values = row.values.data();
  const size_t n = row.cols.size();
  double s0 = 0.0, s1 = 0.0, s2 = 0.0, s3 = 0.0;
  size_t k = begin;
  for (; k + 4 <= n; k += 4) {
    s0 += values[k] * x[cols[k]];
    s1 += values[k + 1] * x[cols[k + 1]];
    s2 += values[k + 2] * x[cols[k + 2]];
    s3 += values[k + 3] * x[cols[k + 3]];
  }
  for (; k < n; ++k) s0 += values[k] * x[cols[k]];
  return (s0 + s1) + (s2 + s3);
}

// Asks for a row's entries ahead of use. Rows live in separate allocations,
// so each pass over rows would otherwise stall at every row's first lines
// until the hardware prefetcher catches up.
inline void PrefetchRow(const SparseRow& row) {
  for (size_t k = 0; k < row.cols.size(); k += 16) __builtin_prefetch(row.cols.data() + k);
  for (size_t k = 0; k < row.values.size(); k += 8) __builtin_prefetch(row.values.data() + k);
}

}  // namespace

void SquareRootFactor::Grow(int count) {
  RISE_CHECK(count >= 0);
  const int n = size();
  rows_.resize(n + count);
  column_sq_.resize(n + count, 0.0);
  d_.conservativeResize(n + count);
  d_.tail(count).setZero();
  column_rows_.resize(n + count);
  dirty_.resize(n + count, 0);
  row_changed_.resize(n + count, 0);
  ratio_.resize(n + count, 0.0);
  for (int i = n; i < n + count; ++i) MarkChanged(i);
}

void SquareRootFactor::UpdateRatio(int i) {
  const SparseRow& row = rows_[i];
  const double sq = column_sq_[i];
  ratio_[i] = row.cols.empty() || row.cols[0] != i || !(sq > 0.0) || !std::isfinite(sq)
                  ? 0.0
                  : std::abs(row.values[0]) / std::sqrt(sq);
}

void SquareRootFactor::MarkChanged(int row) {
  if (!dirty_[row]) {
    dirty_[row] = 1;
    dirty_rows_.push_back(row);
  }
  if (all_changed_ || row_changed_[row]) return;
  row_changed_[row] = 1;
  changed_rows_.push_back(row);
}

void SquareRootFactor::ClearChangedRows() {
  for (int r : changed_rows_) row_changed_[r] = 0;
  changed_rows_.clear();
  all_changed_ = false;
}

void SquareRootFactor::AssignFromLowerTriangular(const Eigen::SparseMatrix<double>& L, const Eigen::VectorXd& d) {
  RISE_CHECK(L.rows() == L.cols() && L.rows() == d.size());
  const int n = static_cast<int>(L.cols());
  rows_.assign(n, SparseRow());
  column_sq_.assign(n, 0.0);
  column_rows_.assign(n, {});
  dirty_.assign(n, 0);
  dirty_rows_.clear();
  snapshot_valid_ = false;
  row_changed_.assign(n, 0);
  changed_rows_.clear();
  all_changed_ = true;
  // Column j of L is row j of R = L^T; CSC columns have increasing row indices.
  for (int j = 0; j < n; ++j) {
    SparseRow& row = rows_[j];
    const size_t count = static_cast<size_t>(L.outerIndexPtr()[j + 1] - L.outerIndexPtr()[j]);
    row.cols.reserve(count);
    row.values.reserve(count);
    for (Eigen::SparseMatrix<double>::InnerIterator it(L, j); it; ++it) {
      RISE_CHECK(it.row() >= j);
      row.cols.push_back(static_cast<int>(it.row()));
      row.values.push_back(it.value());
      if (it.row() > j) column_rows_[it.row()].push_back(j);
      column_sq_[it.row()] += it.value() * it.value();
    }
  }
  ratio_.resize(n);
  for (int j = 0; j < n; ++j) UpdateRatio(j);
  d_ = d;
  residual_squared_ = 0.0;
}

int SquareRootFactor::AddRow(const SparseRow& w, double rhs) {
  RISE_CHECK(w.cols.size() == w.values.size());
  SparseRow& cur = scratch_w_;
  cur.cols.clear();
  cur.values.clear();
  for (size_t k = 0; k < w.cols.size(); ++k) {
    RISE_CHECK(w.cols[k] >= 0 && w.cols[k] < size());
    RISE_CHECK(k == 0 || w.cols[k] > w.cols[k - 1]);
    if (w.values[k] != 0.0) {
      cur.cols.push_back(w.cols[k]);
      cur.values.push_back(w.values[k]);
      column_sq_[w.cols[k]] += w.values[k] * w.values[k];
    }
  }
  double e = rhs;
  int touched = 0;
  while (!cur.cols.empty()) {
    const int c = cur.cols[0];
    SparseRow& row = rows_[c];
    ++touched;
    MarkChanged(c);
    if (row.cols.empty()) {
      // Column c had no information yet: the new row becomes row c as is.
      row = cur;
      for (size_t k = 1; k < row.cols.size(); ++k) column_rows_[row.cols[k]].push_back(c);
      UpdateRatio(c);
      d_[c] = e;
      cur.cols.clear();
      cur.values.clear();
      e = 0.0;
      break;
    }
    // Rotate (row, cur) so that cur's leading entry vanishes:
    // [cs sn; -sn cs] [a; b] = [hypot(a, b); 0].
    const double a = row.values[0];
    const double b = cur.values[0];
    const double r = std::hypot(a, b);
    const double cs = a / r;
    const double sn = b / r;
    SparseRow& out_row = scratch_row_;
    out_row.cols.clear();
    out_row.values.clear();
    SparseRow& next = scratch_next_;
    next.cols.clear();
    next.values.clear();
    out_row.cols.push_back(c);
    out_row.values.push_back(r);
    size_t i = 1, j = 1;
    while (i < row.cols.size() || j < cur.cols.size()) {
      int col;
      double x = 0.0, y = 0.0;
      if (j >= cur.cols.size() || (i < row.cols.size() && row.cols[i] < cur.cols[j])) {
        col = row.cols[i];
        x = row.values[i++];
      } else if (i >= row.cols.size() || cur.cols[j] < row.cols[i]) {
        col = cur.cols[j];
        y = cur.values[j++];
        column_rows_[col].push_back(c);  // fill: row c reads column col from now on.
      } else {
        col = row.cols[i];
        x = row.values[i++];
        y = cur.values[j++];
      }
      out_row.cols.push_back(col);
      out_row.values.push_back(cs * x + sn * y);
      const double rest = -sn * x + cs * y;
      if (rest != 0.0) {
        if (next.cols.empty()) PrefetchRow(rows_[col]);  // the next rotation's row.
        next.cols.push_back(col);
        next.values.push_back(rest);
      }
    }
    entries_rotated_ += static_cast<long long>(out_row.cols.size());
    std::swap(row, out_row);
    UpdateRatio(c);
    const double dc = d_[c];
    d_[c] = cs * dc + sn * e;
    e = -sn * dc + cs * e;
    std::swap(cur, next);
  }
  residual_squared_ += e * e;
  // Columns w reached gained norm; their rows were rotated unless an entry
  // cancelled exactly on the way.
  for (int c : w.cols) UpdateRatio(c);
  return touched;
}

Eigen::VectorXd SquareRootFactor::Solve() const {
  const int n = size();
  Eigen::VectorXd h(n);
  for (int i = n - 1; i >= 0; --i) {
    const SparseRow& row = rows_[i];
    if (row.cols.empty()) {
      h[i] = std::numeric_limits<double>::quiet_NaN();
      continue;
    }
    h[i] = (d_[i] - RowDot(row, 1, h.data())) / row.values[0];
  }
  return h;
}

void SquareRootFactor::TakeSnapshot() const {
  const int n = size();
  snap_start_.assign(static_cast<size_t>(n) + 1, 0);
  snap_diagonal_.assign(n, 0.0);
  for (int i = 0; i < n; ++i) {
    const SparseRow& row = rows_[i];
    for (size_t k = 1; k < row.cols.size(); ++k) ++snap_start_[row.cols[k] + 1];
  }
  for (int j = 0; j < n; ++j) snap_start_[j + 1] += snap_start_[j];
  snap_rows_.resize(snap_start_[n]);
  snap_values_.resize(snap_start_[n]);
  std::vector<int> cursor(snap_start_.begin(), snap_start_.end() - 1);
  for (int i = 0; i < n; ++i) {
    const SparseRow& row = rows_[i];
    if (row.cols.empty()) continue;
    // values[0] is what Solve() divides by, whatever its column.
    snap_diagonal_[i] = row.values[0];
    for (size_t k = 1; k < row.cols.size(); ++k) {
      const int at = cursor[row.cols[k]]++;
      snap_rows_[at] = i;
      snap_values_[at] = row.values[k];
    }
  }
  dirty_.assign(n, 0);
  dirty_rows_.clear();
  snap_size_ = n;
  snapshot_valid_ = true;
}

int SquareRootFactor::SolveChanged(const Eigen::VectorXd& tolerance, Eigen::VectorXd* h, Eigen::VectorXd* propagated,
                                   std::vector<int>* changed_columns) const {
  const int n = size();
  RISE_CHECK(tolerance.size() == n && h->size() == n && propagated->size() == n);
  last_rows_pushed_ = 0;
  // A full solve when R was assigned, and when so many rows were rotated
  // since the snapshot that pushing into the rest would save little: it
  // also takes a fresh snapshot, against which h is then exact.
  if (all_changed_ || !snapshot_valid_ || static_cast<int>(dirty_rows_.size()) > n / 4) {
    Eigen::VectorXd fresh = Solve();
    if (changed_columns != nullptr) {
      for (int i = 0; i < n; ++i) {
        if (all_changed_ || !(fresh[i] == (*h)[i])) changed_columns->push_back(i);
      }
    }
    *h = fresh;
    *propagated = *h;
    TakeSnapshot();
    return n;
  }
  queued_.resize(n, 0);
  pending_.resize(n, 0.0);
  resolve_.resize(n, 0);
  // Every dirty row is solved: it holds the rows rotated this update, and
  // those rotated since the snapshot lie on the same paths to the last
  // column, which nearly every update's changes reach (838 of 845 on a
  // late sphere2500 update). A fill entry only ever lands in a dirty row,
  // so no column needs a list of them. Clean rows are queued by their
  // pending pushes.
  int top = -1;  // the highest queued row.
  for (int r : dirty_rows_) {
    queued_[r] = 1;
    top = std::max(top, r);
  }
  int solved = 0;
  // Rows are solved last first, so that each row is solved after every h_j
  // it reads; a row only queues rows above it, so a downward scan of the
  // marks meets every queued row once and in order (a pass over n bytes,
  // far cheaper than a heap of the thousands of rows queued).
  //
  // A clean row (not rotated since the snapshot) keeps h_i = (d_i - R_i p) /
  // R_ii exactly for the propagated values p, since every change of p_j
  // reaches it as a push; a dirty row is solved from its row, reading h.
  int next = top;
  while (next >= 0) {
    const int i = next;
    queued_[i] = 0;
    next = i - 1;
    while (next >= 0 && !queued_[next] && pending_[next] == 0.0) --next;
    if (next >= 0) {
      if (dirty_[next] || resolve_[next]) PrefetchRow(rows_[next]);
      else __builtin_prefetch(snap_rows_.data() + snap_start_[next]);
    }
    ++solved;
    double hi;
    if (dirty_[i] || resolve_[i]) {
      const SparseRow& row = rows_[i];
      hi = row.cols.empty() ? std::numeric_limits<double>::quiet_NaN()
                            : (d_[i] - RowDot(row, 1, h->data())) / row.values[0];
      resolve_[i] = 0;
    } else {
      hi = (*h)[i] - pending_[i] / snap_diagonal_[i];
      ++last_rows_pushed_;
    }
    pending_[i] = 0.0;
    const double old = (*h)[i];
    (*h)[i] = hi;
    if (changed_columns != nullptr && !(hi == old)) changed_columns->push_back(i);
    const double delta = hi - (*propagated)[i];
    if (!(std::abs(delta) <= tolerance[i])) {
      (*propagated)[i] = hi;
      // A non-finite change cannot be pushed (it would stay in the clean
      // rows until the next snapshot): its readers are re-solved instead.
      const bool finite = std::isfinite(delta);
      // A dirty row takes the push too and discards it when it is solved
      // from its row, which keeps this loop free of a test per entry. A
      // push that sums to exactly zero leaves its row as it is.
      if (i < snap_size_ && snap_start_[i + 1] > snap_start_[i]) {
        const int* rows = snap_rows_.data();
        const double* values = snap_values_.data();
        const int end = snap_start_[i + 1];
        if (finite) {
          for (int k = snap_start_[i]; k < end; ++k) pending_[rows[k]] += values[k] * delta;
        } else {
          for (int k = snap_start_[i]; k < end; ++k) queued_[rows[k]] = resolve_[rows[k]] = 1;
        }
        next = std::max(next, rows[end - 1]);  // a column's rows ascend.
      }
    }
  }
  return solved;
}

int SquareRootFactor::MultiplyChanged(const Eigen::VectorXd& v, const Eigen::VectorXd& v_old,
                                      const std::vector<int>& changed_v, Eigen::VectorXd* Rv) const {
  const int n = size();
  RISE_CHECK(v.size() == n && v_old.size() == n && Rv->size() == n);
  if (all_changed_) {
    *Rv = Multiply(v);
    return n;
  }
  visited_.resize(n, 0);
  int visited = 0;
  for (int i : changed_rows_) {
    (*Rv)[i] = RowDot(rows_[i], 0, v.data());
    visited_[i] = 1;
    ++visited;
  }
  auto add = [&](int i, int j, double dv) {
    if (visited_[i]) return;
    const SparseRow& row = rows_[i];
    const auto it = std::lower_bound(row.cols.begin(), row.cols.end(), j);
    if (it == row.cols.end() || *it != j) return;
    (*Rv)[i] += row.values[static_cast<size_t>(it - row.cols.begin())] * dv;
    ++visited;
  };
  for (int j : changed_v) {
    const double dv = v[j] - v_old[j];
    if (dv == 0.0) continue;
    add(j, j, dv);
    for (int i : column_rows_[j]) add(i, j, dv);
  }
  for (int i : changed_rows_) visited_[i] = 0;
  return visited;
}

Eigen::VectorXd SquareRootFactor::Multiply(const Eigen::VectorXd& v) const {
  RISE_CHECK(v.size() == size());
  Eigen::VectorXd out(size());
  for (int i = 0; i < size(); ++i) {
    out[i] = RowDot(rows_[i], 0, v.data());
  }
  return out;
}

Eigen::VectorXd SquareRootFactor::TransposeMultiply(const Eigen::VectorXd& v) const {
  RISE_CHECK(v.size() == size());
  Eigen::VectorXd out = Eigen::VectorXd::Zero(size());
  for (int i = 0; i < size(); ++i) {
    const SparseRow& row = rows_[i];
    const double vi = v[i];
    if (vi == 0.0) continue;
    for (size_t k = 0; k < row.cols.size(); ++k) out[row.cols[k]] += row.values[k] * vi;
  }
  return out;
}

double SquareRootFactor::DiagonalRatio() const {
  double ratio = 1.0;
  for (double r : ratio_) ratio = std::min(ratio, r);
  return ratio;
}

int SquareRootFactor::FirstZeroDiagonal() const {
  for (int i = 0; i < size(); ++i) {
    const SparseRow& row = rows_[i];
    if (row.cols.empty() || row.cols[0] != i || row.values[0] == 0.0) return i;
  }
  return -1;
}

long long SquareRootFactor::nonzeros() const {
  long long nnz = 0;
  for (const SparseRow& row : rows_) nnz += static_cast<long long>(row.cols.size());
  return nnz;
}

Eigen::SparseMatrix<double> SquareRootFactor::TransposeToLower() const {
  const int n = size();
  Eigen::SparseMatrix<double> L(n, n);
  L.resizeNonZeros(static_cast<Eigen::Index>(nonzeros()));
  int* outer = L.outerIndexPtr();
  int* inner = L.innerIndexPtr();
  double* values = L.valuePtr();
  int k = 0;
  for (int i = 0; i < n; ++i) {
    outer[i] = k;
    const SparseRow& row = rows_[i];
    for (size_t e = 0; e < row.cols.size(); ++e, ++k) {
      inner[k] = row.cols[e];
      values[k] = row.values[e];
    }
  }
  outer[n] = k;
  return L;
}

Eigen::MatrixXd SquareRootFactor::ToDense() const {
  Eigen::MatrixXd R = Eigen::MatrixXd::Zero(size(), size());
  for (int i = 0; i < size(); ++i) {
    const SparseRow& row = rows_[i];
    for (size_t k = 0; k < row.cols.size(); ++k) R(i, row.cols[k]) = row.values[k];
  }
  return R;
}

}  // namespace rise
