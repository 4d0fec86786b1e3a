// SPDX-License-Identifier: BSD-3-Clause
#include "incremental_system.h"

#include <algorithm>
#include <sstream>

#include <Eigen/SparseCore>

#include "rise/core/check.h"
#include "rise/core/parallel.h"
#include "rise/core/timer.h"

#include "rise/linear/sparse_cholesky.h"

namespace rise::internal {
namespace {

std::string Format(double v) {
  std::ostringstream os;
  os.precision(6);
  os << v;
  return os.str();
}

// SquareRootFactor with Givens rows between full relinearizations, which
// reorder (CCOLAMD) and factor J^T J from scratch (CHOLMOD): iSAM 1's R.
class RowSparseSystem final : public IncrementalSystem {
 public:
  explicit RowSparseSystem(const SystemSettings& settings) : settings_(settings) {}

  const SquareRootInformation& factor() const override { return R_; }
  const Eigen::VectorXd& gradient() const override { return g_; }
  int size() const override { return R_.size(); }
  int column(int variable) const override { return col_start_[variable]; }
  bool fluid() const override { return false; }
  IncrementalFactorization kind() const override { return IncrementalFactorization::kRowSparse; }
  void set_regularization(double regularization) override { settings_.regularization = regularization; }
  // Prior rows enter with each column's rows at the time: known only without them.
  Eigen::VectorXd Damping() const override {
    if (settings_.regularization > 0.0) return Eigen::VectorXd();
    Eigen::VectorXd D = Eigen::VectorXd::Zero(R_.size());
    for (int i = 0; i < static_cast<int>(held_.size()) && i < D.size(); ++i) D[i] = held_[i];
    return D;
  }

  void AddVariables(const Problem& problem, int first, int end) override {
    col_start_.resize(end, -1);
    int added = 0;
    for (int v = first; v < end; ++v) {
      if (problem.IsConstant(v)) continue;
      col_start_[v] = R_.size() + added;
      added += problem.dim(v);
    }
    R_.Grow(added);
    g_.conservativeResize(R_.size());
    g_.tail(added).setZero();
  }

  Status Rebuild(const Problem& problem,
                 const LinearizedFactors& all,
                 const std::vector<int>& last,
                 UpdateSummary* u) override {
    Timer t_lin;
    const int n_vars = problem.num_variables();
    const int m = problem.num_factors();
    const int n = R_.size();
    // Order the free variables (block columns).
    std::vector<int> free_vars, compact(n_vars, -1);
    for (int v = 0; v < n_vars; ++v) {
      if (!problem.IsConstant(v)) compact[v] = static_cast<int>(free_vars.size()), free_vars.push_back(v);
    }
    std::vector<std::vector<int>> pattern(m);
    for (int f = 0; f < m; ++f) {
      for (int v : problem.factor(f).variables()) {
        if (compact[v] >= 0) pattern[f].push_back(compact[v]);
      }
      std::sort(pattern[f].begin(), pattern[f].end());
      pattern[f].erase(std::unique(pattern[f].begin(), pattern[f].end()), pattern[f].end());
    }
    std::vector<int> order(free_vars.size());
    for (size_t k = 0; k < order.size(); ++k) order[k] = static_cast<int>(k);
    if (settings_.ordering != IncrementalOrdering::kNatural) {
      std::vector<int> group;
      if (settings_.ordering == IncrementalOrdering::kConstrainedColamd) {
        group.assign(free_vars.size(), 0);
        for (int v : last) {
          if (compact[v] >= 0) group[compact[v]] = 1;
        }
      }
      order = OrderColumns(static_cast<int>(free_vars.size()), pattern, group);
    }
    int col = 0;
    for (int k : order) {
      const int v = free_vars[k];
      col_start_[v] = col;
      col += problem.dim(v);
    }
    RISE_CHECK(col == n);

    // J^T J (upper) and J^T r.
    Eigen::VectorXd b = Eigen::VectorXd::Zero(n);
    std::vector<Eigen::Triplet<double>> triplets;
    for (int i = 0; i < all.size(); ++i) {
      if (problem.IsRemoved(all.ids[i])) continue;
      const Factor& factor = problem.factor(all.ids[i]);
      const int k = factor.residual_dim();
      const std::vector<int>& vars = factor.variables();
      const double* r = all.residual(i);
      for (size_t a = 0; a < vars.size(); ++a) {
        const int va = vars[a];
        if (col_start_[va] < 0 || problem.IsConstant(va)) continue;
        const int da = problem.dim(va);
        const double* Ja = all.jacobian(i, static_cast<int>(a));
        for (int x = 0; x < da; ++x) {
          double s = 0.0;
          for (int row = 0; row < k; ++row) s += Ja[row * da + x] * r[row];
          b[col_start_[va] + x] -= s;
        }
        for (size_t c = 0; c < vars.size(); ++c) {
          const int vc = vars[c];
          if (problem.IsConstant(vc) || col_start_[vc] < col_start_[va]) continue;
          const int dc = problem.dim(vc);
          const double* Jc = all.jacobian(i, static_cast<int>(c));
          for (int x = 0; x < da; ++x) {
            for (int y = 0; y < dc; ++y) {
              const int gi = col_start_[va] + x, gj = col_start_[vc] + y;
              if (gj < gi) continue;
              double s = 0.0;
              for (int row = 0; row < k; ++row) s += Ja[row * da + x] * Jc[row * dc + y];
              triplets.emplace_back(gi, gj, s);
            }
          }
        }
      }
    }
    // A variable whose factors were all removed is held where it is by a
    // unit diagonal (zero right-hand side), which Damping() reports.
    held_.assign(n, 0);
    for (int v = 0; v < n_vars; ++v) {
      if (col_start_[v] < 0 || problem.IsConstant(v) || !problem.factors_of(v).empty()) continue;
      for (int x = 0; x < problem.dim(v); ++x) {
        held_[col_start_[v] + x] = 1;
        triplets.emplace_back(col_start_[v] + x, col_start_[v] + x, 1.0);
      }
    }
    Eigen::SparseMatrix<double> A(n, n);
    A.setFromTriplets(triplets.begin(), triplets.end());
    A.makeCompressed();
    if (settings_.regularization > 0.0) {
      for (int i = 0; i < n; ++i) A.coeffRef(i, i) *= 1.0 + settings_.regularization;
      // coeffRef inserts the diagonal of a column no factor touches yet
      // (a variable added before its factors), which uncompresses A.
      A.makeCompressed();
    }
    u->linearize_time_s += t_lin.ElapsedSeconds();

    Timer t_factor;
    Eigen::SparseMatrix<double> L;
    int failed_column = -1;
    Status status = FactorLowerCholesky(A, &L, &failed_column);
    if (!status.ok()) {
      if (!settings_.damp_on_failure) {
        return Status::Numerical("relinearization: " + status.message() + ": rank-deficient Jacobian");
      }
      double max_diag = 0.0;
      for (int i = 0; i < n; ++i) max_diag = std::max(max_diag, A.coeff(i, i));
      for (double mu = settings_.damping_start; !status.ok() && mu <= settings_.damping_max; mu *= 100.0) {
        Eigen::SparseMatrix<double> D(n, n);
        D.setIdentity();
        Eigen::SparseMatrix<double> damped = A + (mu * std::max(max_diag, 1.0)) * D;
        damped.makeCompressed();
        status = FactorLowerCholesky(damped, &L, &failed_column);
        if (status.ok()) {
          u->damped = true;
          u->message = "relinearization: J^T J not positive definite; damped with mu = " + Format(mu) + " max diag";
        }
      }
      if (!status.ok()) return Status::Numerical("relinearization: " + status.message() + " even with damping");
    }
    const Eigen::VectorXd d = n > 0 ? Eigen::VectorXd(L.triangularView<Eigen::Lower>().solve(b)) : Eigen::VectorXd();
    R_.AssignFromLowerTriangular(L, d);
    // What this rebuild cost, in rotated entries of R (a Givens pass's unit
    // of work, about 8 ns each here): Cholesky's flops, sum_j |L_j|^2, at
    // about 1/24 of an entry each (CHOLMOD's supernodes), and the assembly
    // of J^T J and L at about 7.5 entries per nonzero. Fitted to the
    // rebuilds of sphere2500, torus3D and parking-garage within -45%/+50%
    // (docs/benchmarks.md); counted, not timed, so runs stay deterministic.
    double flops = 0.0;
    for (int j = 0; j < L.outerSize(); ++j) {
      const double c = static_cast<double>(L.outerIndexPtr()[j + 1] - L.outerIndexPtr()[j]);
      flops += c * c;
    }
    rebuild_cost_ = flops / 24.0 + 7.5 * static_cast<double>(L.nonZeros() + static_cast<long long>(triplets.size()));
    folds_since_rebuild_ = 0;
    baseline_fold_work_ = 0.0;
    excess_fold_work_ = 0.0;
    g_ = -b;  // = -R^T d (eq. 29), exactly so when undamped.
    u->rows_touched = n;
    u->factor_time_s += t_factor.ElapsedSeconds();
    return Status::Ok();
  }

  Status Fold(const Problem& problem,
              const LinearizedFactors& rows_in,
              int first_new_factor,
              int new_columns,
              UpdateSummary* u) override {
    // Fold the new factors' rows W into R and d by Givens rotations and
    // update the gradient, g_bar = (g; 0) + W^T r_new (eq. 27).
    Timer t_lin;
    std::vector<SparseRow> rows;
    std::vector<double> rhs;
    for (int e = 0; e < rows_in.size(); ++e) {
      RISE_CHECK(rows_in.ids[e] >= first_new_factor)
          << "the row-sparse factor cannot replace factor " << rows_in.ids[e];
      const Factor& factor = problem.factor(rows_in.ids[e]);
      const int k = factor.residual_dim();
      const double* r = rows_in.residual(e);
      // Blocks sorted by their column in R, so each row's indices increase.
      std::vector<int> blocks;
      for (size_t j = 0; j < factor.variables().size(); ++j) {
        if (!problem.IsConstant(factor.variables()[j])) blocks.push_back(static_cast<int>(j));
      }
      std::sort(blocks.begin(), blocks.end(), [&](int a, int b) {
        return col_start_[factor.variables()[a]] < col_start_[factor.variables()[b]];
      });
      for (int row = 0; row < k; ++row) {
        SparseRow w;
        for (int j : blocks) {
          const int v = factor.variables()[j];
          const int dv = problem.dim(v);
          const double* J = rows_in.jacobian(e, j);
          for (int i = 0; i < dv; ++i) {
            w.cols.push_back(col_start_[v] + i);
            w.values.push_back(J[row * dv + i]);
            g_[col_start_[v] + i] += J[row * dv + i] * r[row];
          }
        }
        rows.push_back(std::move(w));
        rhs.push_back(-r[row]);
      }
    }
    const int n = R_.size();
    if (settings_.regularization > 0.0 && new_columns > 0) {
      // Levenberg-style prior rows sqrt(mu J_i.J_i) e_i on the new columns.
      std::vector<double> column_sq(new_columns, 0.0);
      const int first_new_col = n - new_columns;
      for (const SparseRow& w : rows) {
        for (size_t k = 0; k < w.cols.size(); ++k) {
          if (w.cols[k] >= first_new_col) column_sq[w.cols[k] - first_new_col] += w.values[k] * w.values[k];
        }
      }
      for (int i = 0; i < new_columns; ++i) {
        if (column_sq[i] > 0.0) {
          rows.push_back(SparseRow{{first_new_col + i}, {std::sqrt(settings_.regularization * column_sq[i])}});
          rhs.push_back(0.0);
        }
      }
    }
    u->linearize_time_s += t_lin.ElapsedSeconds();
    Timer t_factor;
    const long long rotated_before = R_.entries_rotated();
    for (size_t i = 0; i < rows.size(); ++i) u->rows_touched += R_.AddRow(rows[i], rhs[i]);
    u->factor_time_s += t_factor.ElapsedSeconds();
    CountFoldWork(static_cast<double>(R_.entries_rotated() - rotated_before));
    return Status::Ok();
  }

  bool OrderingStale(double ratio) const override {
    return ratio > 0.0 && rebuild_cost_ > 0.0 && excess_fold_work_ > ratio * rebuild_cost_;
  }

  bool UpdateStepVectors(const Eigen::VectorXd& q, const Eigen::VectorXd& tolerance, bool with_Rq,
                         StepVectors* sv) override {
    const int n = R_.size();
    auto extend = [n](Eigen::VectorXd* v) {
      const Eigen::Index old = v->size();
      v->conservativeResize(n);
      if (n > old) v->tail(n - old).setZero();
    };
    extend(&sv->h_gn);
    extend(&sv->propagated);
    extend(&sv->q);
    extend(&sv->Rq);
    std::vector<int> changed_q;
    if (with_Rq && !R_.all_rows_changed()) {
      for (int j = 0; j < n; ++j) {
        if (q[j] != sv->q[j]) changed_q.push_back(j);
      }
    }
    // One after the other on this thread. Run beside the solve on a second
    // thread, R q (0.2 ms late on sphere2500) saved less than it cost: the
    // next update's Givens pass then took 1.4 ms instead of 0.9 (rows warm
    // in the other core's cache), and RISE's total rose from 8.1 to 9.0 s.
    sv->rows_solved = R_.SolveChanged(tolerance, &sv->h_gn, &sv->propagated, nullptr);
    if (with_Rq) R_.MultiplyChanged(q, sv->q, changed_q, &sv->Rq);
    if (with_Rq) sv->q = q;
    R_.ClearChangedRows();
    return true;
  }

 private:
  SystemSettings settings_;
  SquareRootFactor R_;
  // Ski rental on the ordering: a rebuild pays off once the Givens work
  // that the aging ordering added (each update's work beyond what the first
  // updates after the rebuild cost) passes what the rebuild cost. Total work
  // would not do: on ring graphs (torus3D) a fresh ordering leaves each
  // update nearly as expensive, so it would rebuild for nothing.
  void CountFoldWork(double work) {
    ++folds_since_rebuild_;
    if (folds_since_rebuild_ <= kBaselineFolds) {
      baseline_fold_work_ += (work - baseline_fold_work_) / folds_since_rebuild_;
    } else {
      excess_fold_work_ += std::max(0.0, work - baseline_fold_work_);
    }
  }
  static constexpr int kBaselineFolds = 5;
  double rebuild_cost_ = 0.0;  // rotated-entry units.
  int folds_since_rebuild_ = 0;
  double baseline_fold_work_ = 0.0;  // mean work of the first kBaselineFolds folds.
  double excess_fold_work_ = 0.0;
  Eigen::VectorXd g_;
  std::vector<int> col_start_;  // per variable: first column in R, -1 when constant.
  std::vector<char> held_;      // per column at the last Rebuild: a variable without factors.
};

// SchurSquareRootFactor fed with the problem's factors: points eliminated
// first, the rest in the dense root in arrival order.
class SchurSystem final : public IncrementalSystem {
 public:
  explicit SchurSystem(const SystemSettings& settings) : R_(MakeOptions(settings)) {}

  const SquareRootInformation& factor() const override { return R_; }
  const Eigen::VectorXd& gradient() const override { return R_.gradient(); }
  int size() const override { return R_.size(); }
  int column(int variable) const override { return index_[variable] < 0 ? -1 : R_.column(index_[variable]); }
  bool fluid() const override { return true; }
  IncrementalFactorization kind() const override { return IncrementalFactorization::kSchur; }
  void set_regularization(double regularization) override { R_.set_regularization(regularization); }
  Eigen::VectorXd Damping() const override { return R_.Damping(); }

  void AddVariables(const Problem& problem, int first, int end) override {
    index_.resize(end, -1);
    std::vector<std::pair<int, bool>> added;
    for (int v = first; v < end; ++v) {
      if (problem.IsConstant(v)) continue;
      index_[v] = R_.num_variables() + static_cast<int>(added.size());
      added.emplace_back(problem.dim(v), IsEliminated(problem, v));
      variable_of_.push_back(v);
    }
    if (!added.empty()) R_.AddVariables(added);
  }

  Status Rebuild(const Problem& problem,
                 const LinearizedFactors& all,
                 const std::vector<int>&,
                 UpdateSummary* u) override {
    R_.Rebuild();
    return Fold(problem, all, 0, 0, u);
  }

  Status Fold(const Problem& problem, const LinearizedFactors& rows, int, int, UpdateSummary* u) override {
    Timer t_set;
    std::vector<int> vars;
    std::vector<const double*> blocks;
    for (int e = 0; e < rows.size(); ++e) {
      const int f = rows.ids[e];
      const Factor& factor = problem.factor(f);
      if (problem.IsRemoved(f) && f < R_.num_factors()) {
        if (!R_.removed(f)) R_.RemoveFactor(f);
        continue;
      }
      vars.clear();
      blocks.clear();
      for (size_t s = 0; s < factor.variables().size(); ++s) {
        const int v = factor.variables()[s];
        if (index_[v] < 0) continue;
        vars.push_back(index_[v]);
        blocks.push_back(rows.jacobian(e, static_cast<int>(s)));
      }
      // Ids stay the problem's: a factor on constant variables only enters with no blocks.
      Status s = R_.SetFactor(f, factor.residual_dim(), vars, rows.residual(e), blocks.data());
      if (!s.ok()) return s;
      if (problem.IsRemoved(f)) R_.RemoveFactor(f);  // removed while staged: its id is taken, its rows are not.
    }
    u->linearize_time_s += t_set.ElapsedSeconds();
    Timer t_factor;
    SchurFactorizeStats stats;
    Status status = R_.Factorize(&stats, !defer_root_);
    defer_root_ = false;
    u->factor_time_s += t_factor.ElapsedSeconds();
    u->points_eliminated = stats.points_eliminated;
    u->points_folded = stats.points_folded;
    u->root_refactored = stats.root_refactored;
    u->eliminate_time_s = stats.eliminate_time_s;
    u->root_time_s = stats.root_time_s;
    u->rows_touched = 0;
    for (int e = 0; e < rows.size(); ++e) u->rows_touched += problem.factor(rows.ids[e]).residual_dim();
    if (!status.ok()) return NameFailure(problem, status);
    if (stats.damped) {
      u->damped = true;
      u->message = stats.message;
    }
    return Status::Ok();
  }

  const SchurSquareRootFactor* schur() const override { return &R_; }
  int schur_index(int variable) const override { return index_[variable]; }
  void DeferRoot() override { defer_root_ = true; }
  Status EnsureFactored(const Problem& problem, UpdateSummary* u) override {
    if (R_.root_factored()) return Status::Ok();
    Timer t_factor;
    SchurFactorizeStats stats;
    Status status = R_.Factorize(&stats);
    if (u != nullptr) {
      u->factor_time_s += t_factor.ElapsedSeconds();
      u->root_time_s += stats.root_time_s;
      u->root_refactored = stats.root_refactored;
    }
    return status.ok() ? status : NameFailure(problem, status);
  }

 private:
  // A failed Factorize, with the variable it failed at named as the problem names it.
  Status NameFailure(const Problem& problem, const Status& status) const {
    const int v = R_.failed_variable();
    const std::string who = v >= 0 ? problem.VariableName(variable_of_[v]) + ": " : std::string();
    return Status::Numerical(who + status.message());
  }
  static SchurFactorOptions MakeOptions(const SystemSettings& s) {
    SchurFactorOptions o;
    o.regularization = s.regularization;
    o.damp_on_failure = s.damp_on_failure;
    o.damping_start = s.damping_start;
    o.damping_max = s.damping_max;
    o.num_threads = s.num_threads;
    return o;
  }
  SchurSquareRootFactor R_;
  bool defer_root_ = false;
  std::vector<int> index_;        // per problem variable: index in R_, -1 when constant.
  std::vector<int> variable_of_;  // per R_ variable: the problem's.
};

// Below this many factors a second thread costs more to wake than it saves:
// a sphere2500 update linearizes two factors, and with two threads its
// linearize phase took 0.14 ms against 0.09 ms on one.
constexpr int kMinFactorsPerThread = 64;

// resize() that keeps half as much again in reserve when it must grow: the
// buffers alternate between a local update's few factors and a full
// relinearization's every factor, and growing to exactly the size asked
// reallocated (and page-faulted) them whenever a full relinearization had
// more factors than the last one.
template <typename T>
void ResizeWithSlack(std::vector<T>* v, size_t n) {
  if (n > v->capacity()) v->reserve(n + n / 2);
  v->resize(n);
}

}  // namespace

Status LinearizeFactors(const Problem& problem,
                        const std::vector<int>& ids,
                        const double* x,
                        Robustification how,
                        bool objective_from_residual,
                        int num_threads,
                        LinearizedFactors* out) {
  const int n = static_cast<int>(ids.size());
  ResizeWithSlack(&out->ids, ids.size());
  std::copy(ids.begin(), ids.end(), out->ids.begin());
  ResizeWithSlack(&out->res_begin, n);
  ResizeWithSlack(&out->slot_begin, n + 1);
  out->jac_begin.clear();
  int res = 0, jac = 0;
  for (int i = 0; i < n; ++i) {
    const Factor& factor = problem.factor(ids[i]);
    out->res_begin[i] = res;
    out->slot_begin[i] = static_cast<int>(out->jac_begin.size());
    res += factor.residual_dim();
    for (int v : factor.variables()) {
      if (problem.IsConstant(v)) {
        out->jac_begin.push_back(-1);
      } else {
        out->jac_begin.push_back(jac);
        jac += factor.residual_dim() * problem.dim(v);
      }
    }
  }
  out->slot_begin[n] = static_cast<int>(out->jac_begin.size());
  ResizeWithSlack(&out->residuals, res);
  ResizeWithSlack(&out->jacobians, jac);
  ResizeWithSlack(&out->objective, n);
  std::vector<char> ok(n, 1);
  ParallelFor(n, n < kMinFactorsPerThread ? 1 : num_threads, [&](int begin, int end, int) {
    std::vector<double*> ptrs;
    for (int i = begin; i < end; ++i) {
      const int f = ids[i];
      const int slots = out->slot_begin[i + 1] - out->slot_begin[i];
      ptrs.assign(slots, nullptr);
      for (int s = 0; s < slots; ++s) {
        const int o = out->jac_begin[out->slot_begin[i] + s];
        if (o >= 0) ptrs[s] = out->jacobians.data() + o;
      }
      double* r = out->residuals.data() + out->res_begin[i];
      // kSqrtCost's residual has |r~|^2 = C; otherwise C comes from the same evaluation.
      const bool from_residual = how == Robustification::kSqrtCost && objective_from_residual;
      ok[i] = problem.Linearize(f, r, ptrs.data(), x, how, from_residual ? nullptr : &out->objective[i]) ? 1 : 0;
      if (!ok[i] || !from_residual) continue;
      double c = 0.0;
      for (int k = 0; k < problem.factor(f).residual_dim(); ++k) c += r[k] * r[k];
      out->objective[i] = c;
    }
  });
  for (int i = 0; i < n; ++i) {
    if (!ok[i]) {
      return Status::Numerical(problem.FactorDescription(ids[i]) +
                               " has an undefined or non-finite residual or Jacobian at the linearization point");
    }
  }
  return Status::Ok();
}

std::unique_ptr<IncrementalSystem> MakeRowSparseSystem(const SystemSettings& settings) {
  return std::make_unique<RowSparseSystem>(settings);
}

std::unique_ptr<IncrementalSystem> MakeSchurSystem(const SystemSettings& settings) {
  return std::make_unique<SchurSystem>(settings);
}

bool IsEliminated(const Problem& problem, int variable) {
  return !problem.IsConstant(variable) && problem.role(variable) == VariableRole::kPoint &&
         problem.dim(variable) <= SchurSquareRootFactor::kMaxPointDim;
}

IncrementalFactorization ChooseFactorization(const Problem& problem, IncrementalFactorization requested) {
  if (requested != IncrementalFactorization::kAuto) return requested;
  bool any = false;
  for (int v = 0; v < problem.num_variables() && !any; ++v) any = IsEliminated(problem, v);
  if (!any) return IncrementalFactorization::kRowSparse;
  for (int f = 0; f < problem.num_factors(); ++f) {
    int points = 0;
    for (int v : problem.factor(f).variables()) points += IsEliminated(problem, v) ? 1 : 0;
    if (points > 1) return IncrementalFactorization::kRowSparse;
  }
  return IncrementalFactorization::kSchur;
}

}  // namespace rise::internal
