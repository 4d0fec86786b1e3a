// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_LINEAR_SCHUR_SQUARE_ROOT_FACTOR_H_
#define RISE_LINEAR_SCHUR_SQUARE_ROOT_FACTOR_H_

#include <cstddef>
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "rise/core/status.h"
#include "rise/linear/square_root_factor.h"

namespace rise {
namespace internal {
// Memory for SchurSquareRootFactor's arenas: 2 MB aligned and, on Linux,
// backed by transparent huge pages where the kernel allows it (first touch
// of a fresh page is expensive on VMs; one fault per chunk instead of 512).
void* AllocateChunk(std::size_t bytes);
void FreeChunk(void* p);
}  // namespace internal

struct SchurFactorOptions {
  // D = regularization * diag(J^T J) on every column (the batch solvers' mu).
  double regularization = 0.0;
  // A point block or the root that is not positive definite is retried with
  // + mu * max diag * I, mu = damping_start, x100 up to damping_max (RISE);
  // false: Factorize fails instead (iSAM's early termination).
  bool damp_on_failure = true;
  double damping_start = 1e-10;
  double damping_max = 1e-2;
  // Recompute the reduced camera system from scratch (no differences) when
  // more than this fraction of the points must be eliminated again.
  double rebuild_fraction = 0.5;
  int num_threads = 1;  // results are identical for every count.
};

// What one Factorize did.
struct SchurFactorizeStats {
  int points_eliminated = 0;  // point blocks updated (eliminated again, or folded),
  int points_folded = 0;      // of which new rows were folded in by Givens rotations.
  int factors_folded = 0;     // factors whose rows entered since the last Factorize.
  bool rebuilt = false;       // the reduced system was recomputed from scratch.
  int root_size = 0;          // scalar columns of the root (the reduced camera system).
  int root_refactored = 0;    // trailing root columns refactored (root_size: all).
  bool damped = false;        // a block needed damping (message says which).
  std::string message;
  double eliminate_time_s = 0.0;  // point blocks and their update of the root.
  double root_time_s = 0.0;       // Cholesky of the root and d.
};

// The square-root information factor with bundle adjustment's structure:
//
//   R = [ R_pp  R_pc ]   each eliminated variable (a point) has its own small
//       [  0    R_cc ]   upper-triangular block R_pp and a row block R_pc on
//                        the root variables (cameras, poses, intrinsics) its
//                        factors touch; R_cc = L^T with L L^T = S, the reduced
//                        camera system S = H_cc + D_c - sum_p R_pc^T R_pc.
//
// Points are eliminated before every root variable, so a new camera causes no
// fill across later points, and a new or relinearized factor re-eliminates
// only its point and updates S by difference. S is dense (a camera sees most
// of its neighbours' points); L is refactored only from the first root column
// whose part of S changed, so with the root in arrival order a new camera
// costs the trailing columns it touches. R^T R = J^T J + D and R^T d = -J^T r
// hold exactly (up to rounding) after each Factorize.
//
// Columns are in variable arrival order (column(v)); R's rows are the points'
// rows in arrival order, then the root's.
class SchurSquareRootFactor final : public SquareRootInformation {
 public:
  explicit SchurSquareRootFactor(const SchurFactorOptions& options = SchurFactorOptions());

  // Appends a variable of `dim` columns; eliminated (dim <= kMaxPointDim)
  // variables get their own block, the others join the root. Returns its index.
  int AddVariable(int dim, bool eliminated);
  // AddVariable for each (dim, eliminated) in turn, the per-column vectors
  // grown once (a camera's new points are thousands of variables); returns
  // the index of the first.
  int AddVariables(const std::vector<std::pair<int, bool>>& variables);
  static constexpr int kMaxPointDim = 6;
  int num_variables() const { return static_cast<int>(vars_.size()); }
  int column(int variable) const { return vars_[variable].col; }
  int dim(int variable) const { return vars_[variable].dim; }
  bool eliminated(int variable) const { return vars_[variable].point >= 0; }
  int root_size() const { return n_root_; }
  int num_points() const { return static_cast<int>(points_.size()); }

  // Stores factor `id`'s linearization: residual r (k) and, per variable
  // vars[j], its k x dim row-major block J_j. A new id must equal
  // num_factors(); an existing one must keep its variables (its old rows are
  // replaced). Fails (changing nothing) when two of vars are eliminated.
  Status SetFactor(int id, int k, const std::vector<int>& vars, const double* r, const double* const* jacobians);
  int num_factors() const { return static_cast<int>(factors_.size()); }
  // Takes factor `id`'s rows out (they leave S now, its point is eliminated
  // again at the next Factorize). A point left without factors is held where
  // it is by a unit block (R_pp = I, d_p = 0, no coupling), which Damping()
  // reports, so the rest of R is that of a problem without it. Removed ids
  // stay taken; setting one again is a bug.
  void RemoveFactor(int id);
  bool removed(int id) const { return factors_[id].removed; }

  // The next Factorize recomputes everything from the stored rows.
  void Rebuild() { rebuild_ = true; }
  void set_regularization(double regularization);
  void set_num_threads(int num_threads) { options_.num_threads = num_threads; }
  const SchurFactorOptions& options() const { return options_; }

  // Re-eliminates the points whose factors changed, updates S and refactors
  // its Cholesky factor from the first changed column. Fails (kNumerical,
  // naming the variable) on a block that is not positive definite when
  // damping is off or exhausted; the factor is then unusable until rebuilt.
  // factor_root false leaves the root's Cholesky factor and d to a later
  // Factorize (a local step reads S itself, BuildLocalModel); until then
  // only the point blocks, S, w, g and the column norms are current.
  Status Factorize(SchurFactorizeStats* stats = nullptr, bool factor_root = true);
  int failed_variable() const { return failed_variable_; }  // after a failed Factorize.
  // Solve, Multiply, d and the diagonal diagnostics read the root's factor.
  bool root_factored() const { return factored_ && root_current_; }

  // The model of a step s on some variables from h0, every other column held
  // at h0: |e - R s|^2 with e = d - R h0 (the conditional model, whose
  // information on the free columns is J^T J's block there, not a marginal).
  // Local vectors hold the root variables' columns first, then the points'.
  struct LocalModel {
    std::vector<int> variables;  // root variables, then eliminated ones (this factor's indices).
    std::vector<int> offset;     // per variable: its first entry in the local vectors.
    int num_roots = 0;           // root variables (the first of `variables`).
    int root_size = 0;           // local entries of the root variables.
    Eigen::VectorXd b;           // R^T e: the model's steepest descent at h0 (half its negative gradient).
    Eigen::VectorXd h_gn;        // the s that minimizes |e - R s|^2.
    Eigen::MatrixXd root;        // S + D on the local root columns, lower triangle.
    Eigen::VectorXd e_points;    // e on the local points' rows, in local order.
    std::vector<int> local_of_root_col;  // per root column: its local entry, or -1.
    // Per local point k, local_refs[ref_begin[k] .. + ref_count[k]) are the
    // indices of its root variables that are local: a late ladybug-73 local
    // point has 5 cameras on average and up to some 40, a few of them local.
    std::vector<int> ref_begin, ref_count, local_refs;
  };
  // Builds m for root variables `roots` and eliminated variables `points`;
  // `points` must hold every point with a factor on one of `roots` (their
  // rows are the only ones, besides the root's, that s changes). Works with
  // the root factored or not. Fails when S + D is not positive definite on
  // the local root columns.
  Status BuildLocalModel(const std::vector<int>& roots,
                         const std::vector<int>& points,
                         const Eigen::VectorXd& h0,
                         LocalModel* m) const;
  // |R s|^2 for a local vector s (zero on every other column).
  double LocalSquaredNorm(const LocalModel& m, const Eigen::VectorXd& s) const;

  // J^T r at the stored rows (= -R^T d), in column order.
  const Eigen::VectorXd& gradient() const { return g_; }
  // The regularization and damping on each column (R^T R - J^T J is diag(D)).
  Eigen::VectorXd Damping() const;

  int size() const override { return n_cols_; }
  Eigen::VectorXd Solve() const override;
  Eigen::VectorXd Multiply(const Eigen::VectorXd& v) const override;
  // One pass over the points for both.
  void SolveAndMultiply(const Eigen::VectorXd& v, Eigen::VectorXd* h, Eigen::VectorXd* Rv) const override;
  // R^T y for y over R's rows (the gradient of a model at a point other than
  // its linearization point: R^T (d - R h)), in one pass over the points.
  Eigen::VectorXd MultiplyTransposed(const Eigen::VectorXd& y) const;
  const Eigen::VectorXd& d() const override { return d_; }
  double DiagonalRatio() const override;
  int FirstZeroDiagonal() const override;
  const std::vector<double>& column_squared_norms() const override { return colsq_; }
  long long nonzeros() const override;
  Eigen::MatrixXd ToDense() const override;

 private:
  struct Variable {
    int dim = 0;
    int col = 0;        // first column (column order).
    int point = -1;     // index in points_, or -1 for a root variable.
    int root = -1;      // index in root_vars_, or -1.
    int root_col = -1;  // first column within the root.
  };
  // Storage for point blocks: chunks that never move (so a growing map costs
  // no copies) and freed blocks kept by size for the next block of that size
  // (a point seen by one more camera frees a block another point grows into).
  template <typename T>
  class Arena {
   public:
    T* Allocate(int n) {
      auto it = free_.find(n);
      if (it != free_.end() && !it->second.empty()) {
        T* p = it->second.back();
        it->second.pop_back();
        return p;
      }
      if (chunks_.empty() || used_ + n > sizes_[current_]) {
        if (chunks_.size() > current_ + 1) {  // a chunk kept by Clear().
          ++current_;
        } else {
          const int size = std::max(n, kChunk);
          T* chunk = static_cast<T*>(internal::AllocateChunk(sizeof(T) * static_cast<std::size_t>(size)));
          std::uninitialized_value_construct_n(chunk, size);
          chunks_.emplace_back(chunk);
          sizes_.push_back(size);
          current_ = chunks_.size() - 1;
        }
        used_ = 0;
        if (sizes_[current_] < n) return Allocate(n);
      }
      T* p = chunks_[current_].get() + used_;
      used_ += n;
      return p;
    }
    void Free(T* p, int n) { free_[n].push_back(p); }
    // Forgets every block but keeps the memory (no page faults on refill).
    void Clear() {
      free_.clear();
      current_ = 0;
      used_ = 0;
    }

   private:
    struct Release {
      void operator()(T* p) const { internal::FreeChunk(p); }  // T is trivially destructible.
    };
    static constexpr int kChunk = static_cast<int>((std::size_t{2} << 20) / sizeof(T));  // 2 MB.
    std::vector<std::unique_ptr<T, Release>> chunks_;
    std::vector<int> sizes_;
    std::size_t current_ = 0;
    int used_ = 0;
    std::map<int, std::vector<T*>> free_;
  };

  // A root variable of a point's R_pc, with what the passes over points need.
  struct RootRef {
    int var = -1;
    int root = -1;      // index in root_vars_ (ownership in parallel scatters).
    int root_col = -1;  // first column within the root.
    int dim = 0;
    int offset = 0;  // first column within R_pc.
  };
  // Elimination::roots is kept in root-column order; lookups bisect it.
  static bool ByRootColumn(const RootRef& a, const RootRef& b) { return a.root_col < b.root_col; }
  // One eliminated variable's block row [R_pp | R_pc | d_p]. The numbers
  // live in arenas (blocks_, refs_) in point order, so that the passes over
  // every point (Solve, Multiply) stream through memory.
  struct Point {
    int var = -1;
    int dim = 0;
    int row = 0;               // first row of R (row order).
    std::vector<int> factors;  // its factors, in arrival order.
    int width = 0;             // columns of R_pc.
    int num_roots = 0;
    double* block = nullptr;          // [R_pp | R_pc] (dim x (dim + width), row-major), then d_p.
    RootRef* refs = nullptr;          // its num_roots RootRefs by increasing root column.
    int capacity = 0;                 // doubles reserved at block (room to grow without moving).
    int ref_capacity = 0;             // RootRefs reserved at refs.
    double damping = 0.0;             // added to the block's diagonal.
    double prior[kMaxPointDim] = {};  // its regularization D_p (mu diag(J^T J) when last eliminated in full).
    bool in_root = false;             // its -R_pc^T R_pc and R_pc^T d_p are in S and w_.
    std::vector<int> pending;         // factors new since the last Factorize (their rows are not in the block).
    bool replaced = false;            // one of its factors was set again (relinearized) since then.
  };
  struct FactorRows {
    int k = 0;
    int point = -1;       // index in points_, or -1.
    int point_slot = -1;  // slot of the point in vars.
    std::vector<int> vars;
    std::vector<int> block;  // per slot: offset of its k x dim block in data.
    double* data = nullptr;  // r (k), then the blocks.
    bool removed = false;    // its rows are zero and its point no longer lists it.
  };
  // A point's new block, computed before it replaces the old one.
  struct Elimination {
    std::vector<RootRef> roots;
    int width = 0;
    std::vector<double> R, d, g, diag;
    double damping = 0.0;
    double prior[kMaxPointDim] = {};
    bool ok = true;
    // Folded by Givens rotations (new factors only): the rows they leave on
    // the roots, [L | e] (leftover_rows x (width + 1)), update S by L^T L.
    bool givens = false;
    int leftover_rows = 0;
    std::vector<double> L, row;
  };

  void GrowRoot(int new_size);
  // AddVariables' bookkeeping for one variable; the per-column vectors are
  // the caller's to grow.
  void AppendVariable(int dim, bool eliminated);
  // Adds sign * J_a^T J_b (root slots of factor f) to S (unless !with_S), J^T
  // r to g and squared column norms to diag_ for the root columns of factor
  // f, for the root variables that thread `part` of `parts` owns.
  void FoldRootRows(int f, double sign, int part, int parts, bool with_S = true);
  // Appends the root variables of these factors to e->roots, then sorts and
  // deduplicates them by root column and lays out their offsets (e->width).
  void AddRoots(const std::vector<int>& factor_ids, Elimination* e) const;
  void EliminatePoint(int p, Elimination* e) const;
  // Folds a point's pending (new) factors into its stored block by Givens
  // rotations (paper eqs. 14-21 on one block); false when the result is
  // not safely positive definite (the caller eliminates it in full).
  bool FoldPointRows(int p, Elimination* e) const;
  // w_ += -J_c^T r - L^T e for a folded point (its S += L^T L is
  // ScatterRows'; the new factors' J_c^T J_c entered S neither way:
  // FoldRootRows skipped it).
  void ScatterFoldedRhs(int p, const Elimination& e);
  // w_ += sign * R_pc^T d for one block (+1: a new block enters, -1: an old
  // one leaves; its sign * (-R_pc^T R_pc) is ScatterRows').
  void ScatterPointRhs(const RootRef* roots, int num_roots, int width, int dim, const double* R, const double* d,
                       double sign);
  // S's change for the eliminated points fresh[0 .. np) (dirty_points_). On a
  // large root, block row by block row: each row's updates in point order,
  // so every block sums as it does point by point, while the row's few tens
  // of kilobytes stay in cache. On a small one, point by point.
  void ScatterRows(const std::vector<Elimination>& fresh, int np);
  struct RowUpdate {
    int i = 0;          // index in fresh and dirty_points_.
    int kind = 0;       // kFoldedRows, kOldBlock or kNewBlock.
    int index = 0;      // the row's root variable in that update's root list.
  };
  static constexpr int kFoldedRows = 0, kOldBlock = 1, kNewBlock = 2;
  std::vector<std::vector<RowUpdate>> row_updates_;  // per root variable; scratch of ScatterRows.
  // One of ScatterRows' updates: a point's blocks in one block row of S.
  void ScatterUpdate(const std::vector<Elimination>& fresh, const RowUpdate& u);
  const double* BlockOf(const Point& P) const { return P.block; }
  // Asks for a point's block and root references ahead of a pass that reads
  // them: a local step's points lie scattered over the arenas, and a late
  // ladybug-73 local model's pass took 0.41 ms without, 0.32 with.
  void Prefetch(const Point& P) const {
#if defined(__GNUC__)
    const int n = P.dim * (P.dim + P.width) + P.dim;
    for (int o = 0; o < n; o += 8) __builtin_prefetch(P.block + o);
    __builtin_prefetch(P.refs);
#endif
  }
  const RootRef* RefsOf(const Point& P) const { return P.refs; }
  // Writes a point's new block into the arenas (in place when it fits).
  void Store(int p, const Elimination& e);
  Status FactorRoot(SchurFactorizeStats* stats);
  // The passes over every point: h = R^-1 d and/or R v (null to skip).
  void PointPass(const Eigen::VectorXd* v, Eigen::VectorXd* h, Eigen::VectorXd* Rv) const;
  void ComputeD();

  SchurFactorOptions options_;
  std::vector<Variable> vars_;
  std::vector<Point> points_;
  std::vector<int> root_vars_;
  std::vector<FactorRows> factors_;
  Arena<double> rows_;  // the factors' r and J: never moved, so a growing problem copies nothing.
  Arena<double> blocks_;
  Arena<RootRef> refs_;
  std::vector<int> queued_;  // factors whose new rows are not yet folded.
  std::vector<char> factor_queued_;
  std::vector<char> point_dirty_;
  std::vector<int> dirty_points_;
  std::vector<Elimination> fresh_;  // scratch of Factorize, kept: no allocation per update.
  static constexpr char kFolded = 2;  // point_dirty_ of a point Factorize folds by Givens rotations.
  int n_cols_ = 0, n_root_ = 0, point_rows_ = 0;
  bool rebuild_ = true;
  int root_dirty_from_ = 0;  // first root column of S or D changed since the last Factorize.
  // The root's S = J_c^T J_c - sum_p R_pc^T R_pc (no D), lower triangle, by
  // block rows: root variable a's rows and columns 0 .. its last, column-major
  // with leading dimension dim_a, from S_[rows_of_[a].offset]. A 9 x 9 block
  // is 81 contiguous doubles, ten cache lines where a column-major S spread
  // it over eighteen, and a new camera's block row goes at the end.
  struct BlockRow {
    std::size_t offset = 0;
    int dim = 0;
    int root_col = 0;
  };
  std::vector<double> S_;
  std::vector<BlockRow> rows_of_;  // per root variable.
  std::vector<int> root_of_col_;   // per root column: its root variable.
  // Block (a, b) of S for b at root column rc_b <= a's (leading dimension dim_a).
  double* SBlock(int a, int rc_b) {
    return S_.data() + rows_of_[a].offset + static_cast<std::size_t>(rc_b) * rows_of_[a].dim;
  }
  // S(i, j), from whichever triangle holds it.
  double SAt(int i, int j) const {
    if (j > i) std::swap(i, j);
    const BlockRow& r = rows_of_[root_of_col_[i]];
    return S_[r.offset + static_cast<std::size_t>(j) * r.dim + (i - r.root_col)];
  }
  // out[x] += (S v)_{rc_a + x} over the rows of root variable a.
  void AddSRowsTimes(int a, const double* v, double* out) const;
  Eigen::MatrixXd L_;        // lower Cholesky factor of S + D, leading n_root_ block.
  Eigen::VectorXd w_;        // root: sum_p R_pc^T d_p.
  Eigen::VectorXd g_;        // J^T r, column order.
  Eigen::VectorXd diag_;     // diag(J^T J), column order.
  Eigen::VectorXd d_;        // row order.
  std::vector<double> colsq_;
  double root_damping_ = 0.0;
  bool factored_ = false;
  bool root_current_ = false;  // L_ and d_ match S (false after Factorize(stats, false)).
  int failed_variable_ = -1;
};

}  // namespace rise

#endif  // RISE_LINEAR_SCHUR_SQUARE_ROOT_FACTOR_H_
