// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_LINEAR_SQUARE_ROOT_FACTOR_H_
#define RISE_LINEAR_SQUARE_ROOT_FACTOR_H_

#include <vector>

#include <Eigen/Core>
#include <Eigen/SparseCore>

namespace rise {

// One row of a sparse matrix: strictly increasing column indices and values.
struct SparseRow {
  std::vector<int> cols;
  std::vector<double> values;
};

// What the incremental solvers read from a square-root information factor:
// R (n x n, upper triangular in the factor's own elimination order) and d
// with R^T R = J^T J + D and R^T d = -J^T r (D: regularization and damping
// rows), so that Algorithm 4 runs unchanged on any structure. Vectors over
// the unknowns are in column order; Multiply's result and d() in R's row order.
class SquareRootInformation {
 public:
  virtual ~SquareRootInformation() = default;
  virtual int size() const = 0;
  // h with R h = d (the Gauss-Newton step, eq. 22); non-finite where R is singular.
  virtual Eigen::VectorXd Solve() const = 0;
  virtual Eigen::VectorXd Multiply(const Eigen::VectorXd& v) const = 0;  // R v
  // h = Solve() and Rv = Multiply(v), in one pass where the structure allows.
  virtual void SolveAndMultiply(const Eigen::VectorXd& v, Eigen::VectorXd* h, Eigen::VectorXd* Rv) const {
    *h = Solve();
    *Rv = Multiply(v);
  }
  virtual const Eigen::VectorXd& d() const = 0;
  // min_i |R_ii| / |R e_i| (scale-free per column); 0 with an empty row or a
  // non-finite entry, 1 when size() == 0.
  virtual double DiagonalRatio() const = 0;
  virtual int FirstZeroDiagonal() const = 0;  // a column, or -1 when every diagonal is nonzero.
  // |R e_i|^2 = (J^T J + D)_ii per column.
  virtual const std::vector<double>& column_squared_norms() const = 0;
  virtual long long nonzeros() const = 0;
  virtual Eigen::MatrixXd ToDense() const = 0;  // rows in row order; for tests and small problems.
};

// The square-root information factor of iSAM: an n x n upper-triangular R and
// its right-hand side d, so that |J h + r|^2 = |R h - d|^2 + |e|^2 for all h.
// Rows are stored as sparse vectors, so a Givens pass touches only the rows
// on the path of the new row's nonzeros (the elimination-tree path of its
// leading column) and nothing else; Q is never formed. Row order = column order.
class SquareRootFactor final : public SquareRootInformation {
 public:
  SquareRootFactor() = default;

  int size() const override { return static_cast<int>(rows_.size()); }
  // Appends `count` columns (new variables at the end of the ordering), with
  // empty rows until measurement rows are folded in.
  void Grow(int count);
  // Replaces R by the transpose of a lower-triangular CSC L (R = L^T, as from a
  // Cholesky factorization of J^T J) and d by `d`.
  void AssignFromLowerTriangular(const Eigen::SparseMatrix<double>& L, const Eigen::VectorXd& d);

  // Folds the measurement row (w, rhs) into (R, d) with Givens rotations
  // (eqs. 14-21): afterwards |R h - d|^2 + e^2 gains (w.h - rhs)^2. Returns the
  // number of rows of R that were rotated. Column indices must be < size().
  int AddRow(const SparseRow& w, double rhs);

  // h with R h = d (back-substitution). Zero diagonals give non-finite entries;
  // check MinAbsDiagonal() first where that matters.
  Eigen::VectorXd Solve() const override;
  Eigen::VectorXd Multiply(const Eigen::VectorXd& v) const override;  // R v
  Eigen::VectorXd TransposeMultiply(const Eigen::VectorXd& v) const;  // R^T v
  // Each pivot against its column's norm (= the norm of J's column, which
  // rotations preserve), so the test is scale-free per variable.
  double DiagonalRatio() const override;
  int FirstZeroDiagonal() const override;
  // |R e_i|^2 = |J e_i|^2 per column (J: every row folded in, or factored).
  const std::vector<double>& column_squared_norms() const override { return column_sq_; }

  const Eigen::VectorXd& d() const override { return d_; }
  // Squared norm of the part of the right-hand sides R cannot explain (|e|^2),
  // accumulated by AddRow since the last Assign.
  double residual_squared() const { return residual_squared_; }
  long long nonzeros() const override;
  Eigen::MatrixXd ToDense() const override;
  // L = R^T as CSC (column i = row i, structural zeros kept), e.g. for
  // marginal covariances from R's own pattern (rise/linear/marginals.h).
  Eigen::SparseMatrix<double> TransposeToLower() const;

  // Entries written by Givens rotations since construction (a count of the
  // work AddRow did, to weigh against refactoring from scratch).
  long long entries_rotated() const { return entries_rotated_; }

  // Rows rotated, assigned or appended since the last ClearChangedRows()
  // (every row after AssignFromLowerTriangular): where R and d changed, so
  // where an incremental solve or product must start.
  const std::vector<int>& changed_rows() const { return changed_rows_; }
  bool all_rows_changed() const { return all_changed_; }
  void ClearChangedRows();
  // The rows i < j with a structural nonzero R_ij (the column index that
  // propagates a change of h_j to the rows that read it).
  const std::vector<int>& rows_of_column(int j) const { return column_rows_[j]; }

  // Partial back-substitution (ISAM2's wildfire on R's rows): h holds a
  // solution for an earlier R; rows rotated since the last full solve are
  // solved again, and so, from the last row up, is every row that reads an
  // h_j whose value moved by more than tolerance[j] since it was last
  // propagated (propagated[j] holds that value). A row Givens has not
  // rotated since the last full solve takes such a change as
  // R_ij (h_j - propagated_j) from a by-column copy of R made then, instead
  // of reading its whole row again.
  // tolerance 0 reproduces Solve() to rounding. Columns whose h changed are
  // appended to *changed_columns (unless null).
  // Returns the number of rows solved. h and propagated are of size().
  int SolveChanged(const Eigen::VectorXd& tolerance, Eigen::VectorXd* h, Eigen::VectorXd* propagated,
                   std::vector<int>* changed_columns) const;
  // Of the rows the last SolveChanged solved, those updated from pushed
  // changes rather than re-solved from their row.
  int last_rows_pushed() const { return last_rows_pushed_; }
  // Rv kept up to date for v: rows in changed_rows() are multiplied again,
  // and each column j in changed_v (v_j != v_old_j) adds R_ij (v_j - v_old_j)
  // to the other rows reading it. Returns the number of rows visited.
  int MultiplyChanged(const Eigen::VectorXd& v, const Eigen::VectorXd& v_old, const std::vector<int>& changed_v,
                      Eigen::VectorXd* Rv) const;

 private:
  void MarkChanged(int row);
  void UpdateRatio(int i);

  std::vector<SparseRow> rows_;  // row i starts at column i when nonempty.
  Eigen::VectorXd d_;
  // |R e_i|^2 per column, kept up to date without a pass over R: rotations
  // preserve column norms, so each AddRow just adds its squares.
  std::vector<double> column_sq_;
  double residual_squared_ = 0.0;
  std::vector<std::vector<int>> column_rows_;  // per column j: rows i < j with R_ij structurally nonzero.
  long long entries_rotated_ = 0;
  std::vector<double> ratio_;  // per row: |R_ii| / |R e_i| (0 when empty), kept by AddRow.
  std::vector<int> changed_rows_;
  std::vector<char> row_changed_;
  bool all_changed_ = true;
  // SolveChanged's scratch: a mark per row still to solve.
  mutable std::vector<char> queued_;
  // R by columns at the last full solve (strictly upper entries) and its
  // diagonal. A row not rotated since then (not dirty) still holds exactly
  // these values, so a change of h_j reaches it as one multiply-add into
  // pending_ rather than a re-read of the row, which on a late sphere2500
  // update is 5.8k rows and 1M entries of the 1.1M read.
  void TakeSnapshot() const;
  mutable bool snapshot_valid_ = false;
  mutable int snap_size_ = 0;  // columns (= rows) in the snapshot.
  mutable std::vector<int> snap_start_, snap_rows_;
  mutable std::vector<double> snap_values_, snap_diagonal_;
  // Per row: rotated, set or appended since the snapshot; and those rows.
  mutable std::vector<char> dirty_;
  mutable std::vector<int> dirty_rows_;
  // Per clean row: sum_j R_ij (h_j - propagated_j) not yet applied; nonzero
  // also marks the row for SolveChanged's scan.
  mutable std::vector<double> pending_;
  mutable std::vector<char> resolve_;    // per row: re-solve in full (a non-finite change reached it).
  mutable int last_rows_pushed_ = 0;
  mutable std::vector<char> visited_;  // MultiplyChanged's: the two may run side by side.
  SparseRow scratch_row_, scratch_w_, scratch_next_;  // reused by AddRow: no allocation per rotation.
};

}  // namespace rise

#endif  // RISE_LINEAR_SQUARE_ROOT_FACTOR_H_
