// SPDX-License-Identifier: BSD-3-Clause
#include "rise/solve/incremental.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include <Eigen/SparseCore>

#include "../linear/incremental_support.h"
#include "rise/core/check.h"
#include "rise/core/parallel.h"
#include "rise/core/timer.h"
#include "rise/linear/square_root_factor.h"
#include "rise/solve/trust_region.h"

namespace rise {
namespace {

std::string Format(double v) {
  std::ostringstream os;
  os.precision(6);
  os << v;
  return os.str();
}

bool AllFinite(const Eigen::VectorXd& v) { return v.allFinite(); }

}  // namespace

const char* IncrementalMethodName(IncrementalMethod method) {
  return method == IncrementalMethod::kRise ? "rise" : "isam";
}

Status IncrementalOptions::Validate() const {
  std::ostringstream os;
  if (!(initial_radius > 0.0) || !std::isfinite(initial_radius)) {
    os << "IncrementalOptions::initial_radius = " << initial_radius << ": must be finite and > 0";
  } else if (!(max_radius >= initial_radius)) {
    os << "IncrementalOptions::max_radius = " << max_radius << ": must be >= initial_radius";
  } else if (relinearize_every < 1) {
    os << "IncrementalOptions::relinearize_every = " << relinearize_every << ": must be >= 1";
  } else if (!(singular_tolerance >= 0.0 && singular_tolerance < 1.0)) {
    os << "IncrementalOptions::singular_tolerance = " << singular_tolerance << ": must be in [0, 1)";
  } else if (!(damping_start > 0.0) || !(damping_max >= damping_start)) {
    os << "IncrementalOptions: need 0 < damping_start (" << damping_start << ") <= damping_max (" << damping_max
       << ")";
  } else if (!(regularization >= 0.0 && regularization < 1.0)) {
    os << "IncrementalOptions::regularization = " << regularization << ": must be in [0, 1)";
  } else if (num_threads < 1) {
    os << "IncrementalOptions::num_threads = " << num_threads << ": must be >= 1";
  } else {
    return Status::Ok();
  }
  return Status::InvalidArgument(os.str());
}

// Everything Algorithm 4 caches between updates. Vectors over the tangent
// space are in R's column order; each free variable owns a contiguous range.
struct IncrementalSolver::State {
  SquareRootFactor R;
  Eigen::VectorXd g;           // J^T r at the linearization point (objective / 2 units).
  Eigen::VectorXd h_accepted;  // last accepted step from x_lin (zero-padded for new variables).
  std::vector<double> x_lin;   // linearization point: a full parameter snapshot.
  double objective_lin = 0.0;  // S(x_lin) over every incorporated factor.
  double radius = 0.0;
  int known_variables = 0;
  int known_factors = 0;
  int updates = 0;
  std::vector<int> col_start;  // per variable: first column in R, -1 when constant.
  std::vector<int> newest;     // variables that arrived in the latest update (CCOLAMD keeps them last).
  // S per factor at the current estimate; valid[f] false until evaluated there.
  std::vector<double> factor_objective;
  std::vector<char> factor_valid;
  std::string failure;
  bool moved_by_caller = false;  // SetValues since the last step: relinearize.
};

IncrementalSolver::IncrementalSolver(const IncrementalOptions& options)
    : options_(options), state_(std::make_unique<State>()) {
  const Status s = options_.Validate();
  RISE_CHECK(s.ok()) << s.message();
  state_->radius = options_.initial_radius;
  summary_.method = IncrementalMethodName(options_.method);
  // Online, nothing "converges": the estimate is usable after every update.
  summary_.termination = TerminationType::kNoConvergence;
  summary_.message = "no updates yet";
  summary_.iterations = 0;
  summary_.accepted_steps = 0;
  summary_.linear_solves = 0;
  summary_.total_time_s = 0.0;
  summary_.num_threads = options_.num_threads;
}

IncrementalSolver::~IncrementalSolver() = default;

int IncrementalSolver::AddVariable(Manifold manifold, VariableRole role, const double* values, int dim) {
  return problem_.AddVariable(manifold, role, values, dim);
}

int IncrementalSolver::AddFactor(std::unique_ptr<Factor> factor, const RobustKernel& kernel) {
  return problem_.AddFactor(std::move(factor), kernel);
}

void IncrementalSolver::SetConstant(int variable, bool constant) {
  RISE_CHECK(variable >= state_->known_variables)
      << "IncrementalSolver::SetConstant: variable " << variable << " is already being estimated";
  problem_.SetConstant(variable, constant);
}

void IncrementalSolver::set_regularization(double regularization) {
  RISE_CHECK(regularization >= 0.0 && regularization < 1.0) << "regularization " << regularization;
  options_.regularization = regularization;
}

void IncrementalSolver::SetValues(int variable, const double* values) {
  State& st = *state_;
  RISE_CHECK(variable >= 0 && variable < st.known_variables)
      << "IncrementalSolver::SetValues: variable " << variable << " is not being estimated yet (use mutable_problem())";
  RISE_CHECK(!problem_.IsConstant(variable)) << "IncrementalSolver::SetValues: variable " << variable << " is constant";
  std::copy_n(values, problem_.dim(variable), problem_.mutable_values(variable));
  for (int f : problem_.factors_of(variable)) {
    if (f >= st.known_factors) continue;  // staged: evaluated by the next step.
    objective_ -= st.factor_objective[f];
    st.factor_objective[f] = problem_.FactorObjective(f);
    objective_ += st.factor_objective[f];
  }
  st.moved_by_caller = true;
}

UpdateSummary IncrementalSolver::Update() { return Step(false); }
UpdateSummary IncrementalSolver::Relinearize() { return Step(true); }

UpdateSummary IncrementalSolver::Step(bool force_relinearize) {
  State& st = *state_;
  Timer total;
  UpdateSummary u;
  u.update = st.updates + 1;
  u.new_variables = problem_.num_variables() - st.known_variables;
  u.new_factors = problem_.num_factors() - st.known_factors;
  if (failed_) {
    u.failed = true;
    u.message = st.failure;
    return u;
  }
  ++st.updates;
  const bool rise = options_.method == IncrementalMethod::kRise;
  const int threads = options_.num_threads;
  const Robustification how = options_.robustification;

  auto fail = [&](const std::string& message) {
    failed_ = true;
    st.failure = message;
    u.failed = true;
    u.accepted = false;
    u.message = message;
    u.objective = objective_;
    u.time_s = total.ElapsedSeconds();
    summary_.termination = TerminationType::kFailure;
    summary_.message = "update " + std::to_string(u.update) + ": " + message;
    summary_.total_time_s += u.time_s;
    updates_.push_back(u);
    return u;
  };

  // 1. New variables: appended at the end of R's ordering, with zero-padded
  // g and h; their linearization point is their initial value.
  const int n_vars = problem_.num_variables();
  st.newest.clear();
  int added_cols = 0;
  st.col_start.resize(n_vars, -1);
  for (int v = st.known_variables; v < n_vars; ++v) {
    st.newest.push_back(v);
    if (problem_.IsConstant(v)) continue;
    st.col_start[v] = st.R.size() + added_cols;
    added_cols += problem_.dim(v);
  }
  st.R.Grow(added_cols);
  const int n = st.R.size();
  st.g.conservativeResize(n);
  st.g.tail(added_cols).setZero();
  st.h_accepted.conservativeResize(n);
  st.h_accepted.tail(added_cols).setZero();
  const std::vector<double>& estimate = problem_.parameters();
  const size_t old_size = st.x_lin.size();
  st.x_lin.resize(estimate.size());
  std::copy(estimate.begin() + static_cast<long>(old_size), estimate.end(), st.x_lin.begin() + static_cast<long>(old_size));
  st.known_variables = n_vars;

  const int m = problem_.num_factors();
  st.factor_objective.resize(m, 0.0);
  st.factor_valid.resize(m, 0);
  const int first_new_factor = st.known_factors;
  st.known_factors = m;

  // Per factor: robustified residual and Jacobian blocks (row-major k x dim).
  auto linearize = [&](int f, const double* params, std::vector<double>* r, std::vector<std::vector<double>>* J) {
    const Factor& factor = problem_.factor(f);
    const int k = factor.residual_dim();
    const int arity = static_cast<int>(factor.variables().size());
    r->resize(k);
    J->resize(arity);
    std::vector<double*> ptrs(arity, nullptr);
    for (int j = 0; j < arity; ++j) {
      const int v = factor.variables()[j];
      if (problem_.IsConstant(v)) continue;
      (*J)[j].resize(static_cast<size_t>(k) * problem_.dim(v));
      ptrs[j] = (*J)[j].data();
    }
    return problem_.Linearize(f, r->data(), ptrs.data(), params, how);
  };

  u.relinearized = force_relinearize || st.moved_by_caller || (st.updates % options_.relinearize_every == 0);
  st.moved_by_caller = false;
  if (u.relinearized) {
    // 3. Relinearization: every factor at the current estimate, new ordering,
    // R from scratch (Cholesky of J^T J: R = L^T, as the original iSAM does).
    Timer t_lin;
    st.x_lin = estimate;
    st.h_accepted.setZero();
    // Order the free variables (block columns).
    std::vector<int> free_vars, compact(n_vars, -1);
    for (int v = 0; v < n_vars; ++v) {
      if (!problem_.IsConstant(v)) compact[v] = static_cast<int>(free_vars.size()), free_vars.push_back(v);
    }
    std::vector<std::vector<int>> pattern(m);
    for (int f = 0; f < m; ++f) {
      for (int v : problem_.factor(f).variables()) {
        if (compact[v] >= 0) pattern[f].push_back(compact[v]);
      }
      std::sort(pattern[f].begin(), pattern[f].end());
      pattern[f].erase(std::unique(pattern[f].begin(), pattern[f].end()), pattern[f].end());
    }
    std::vector<int> order(free_vars.size());
    for (size_t k = 0; k < order.size(); ++k) order[k] = static_cast<int>(k);
    if (options_.ordering != IncrementalOrdering::kNatural) {
      std::vector<int> group;
      if (options_.ordering == IncrementalOrdering::kConstrainedColamd) {
        group.assign(free_vars.size(), 0);
        for (int v : st.newest) {
          if (compact[v] >= 0) group[compact[v]] = 1;
        }
      }
      order = internal::OrderColumns(static_cast<int>(free_vars.size()), pattern, group);
    }
    int col = 0;
    for (int k : order) {
      const int v = free_vars[k];
      st.col_start[v] = col;
      col += problem_.dim(v);
    }
    RISE_CHECK(col == n);

    // Linearize all factors in parallel, then assemble J^T J (upper) and J^T r.
    std::vector<std::vector<double>> residuals(m);
    std::vector<std::vector<std::vector<double>>> jacobians(m);
    std::vector<char> ok(m, 1);
    ParallelFor(m, threads, [&](int begin, int end, int) {
      for (int f = begin; f < end; ++f) {
        ok[f] = linearize(f, st.x_lin.data(), &residuals[f], &jacobians[f]) ? 1 : 0;
        // kSqrtCost's residual has |r~|^2 = C: no second evaluation needed.
        if (how == Robustification::kSqrtCost && ok[f]) {
          double c = 0.0;
          for (double x : residuals[f]) c += x * x;
          st.factor_objective[f] = c;
        } else {
          st.factor_objective[f] = problem_.FactorObjective(f, st.x_lin.data());
        }
        st.factor_valid[f] = 1;
      }
    });
    for (int f = 0; f < m; ++f) {
      if (!ok[f]) return fail("factor " + std::to_string(f) + " is undefined or not finite at the linearization point");
    }
    Eigen::VectorXd b = Eigen::VectorXd::Zero(n);
    std::vector<Eigen::Triplet<double>> triplets;
    for (int f = 0; f < m; ++f) {
      const Factor& factor = problem_.factor(f);
      const int k = factor.residual_dim();
      const std::vector<int>& vars = factor.variables();
      for (size_t a = 0; a < vars.size(); ++a) {
        const int va = vars[a];
        if (st.col_start[va] < 0 || problem_.IsConstant(va)) continue;
        const int da = problem_.dim(va);
        const double* Ja = jacobians[f][a].data();
        for (int i = 0; i < da; ++i) {
          double s = 0.0;
          for (int row = 0; row < k; ++row) s += Ja[row * da + i] * residuals[f][row];
          b[st.col_start[va] + i] -= s;
        }
        for (size_t c = 0; c < vars.size(); ++c) {
          const int vc = vars[c];
          if (problem_.IsConstant(vc) || st.col_start[vc] < st.col_start[va]) continue;
          const int dc = problem_.dim(vc);
          const double* Jc = jacobians[f][c].data();
          for (int i = 0; i < da; ++i) {
            for (int j = 0; j < dc; ++j) {
              const int gi = st.col_start[va] + i, gj = st.col_start[vc] + j;
              if (gj < gi) continue;
              double s = 0.0;
              for (int row = 0; row < k; ++row) s += Ja[row * da + i] * Jc[row * dc + j];
              triplets.emplace_back(gi, gj, s);
            }
          }
        }
      }
    }
    Eigen::SparseMatrix<double> A(n, n);
    A.setFromTriplets(triplets.begin(), triplets.end());
    A.makeCompressed();
    if (options_.regularization > 0.0) {
      for (int i = 0; i < n; ++i) A.coeffRef(i, i) *= 1.0 + options_.regularization;
    }
    u.linearize_time_s = t_lin.ElapsedSeconds();

    Timer t_factor;
    Eigen::SparseMatrix<double> L;
    int failed_column = -1;
    Status status = internal::FactorLowerCholesky(A, &L, &failed_column);
    if (!status.ok()) {
      if (!rise) return fail("relinearization: " + status.message() + ": rank-deficient Jacobian");
      double max_diag = 0.0;
      for (int i = 0; i < n; ++i) max_diag = std::max(max_diag, A.coeff(i, i));
      for (double mu = options_.damping_start; !status.ok() && mu <= options_.damping_max; mu *= 100.0) {
        Eigen::SparseMatrix<double> D(n, n);
        D.setIdentity();
        Eigen::SparseMatrix<double> damped = A + (mu * std::max(max_diag, 1.0)) * D;
        damped.makeCompressed();
        status = internal::FactorLowerCholesky(damped, &L, &failed_column);
        if (status.ok()) {
          u.damped = true;
          u.message = "relinearization: J^T J not positive definite; damped with mu = " + Format(mu) + " max diag";
          summary_.warnings.push_back("update " + std::to_string(u.update) + ": " + u.message);
        }
      }
      if (!status.ok()) return fail("relinearization: " + status.message() + " even with damping");
    }
    const Eigen::VectorXd d = n > 0 ? Eigen::VectorXd(L.triangularView<Eigen::Lower>().solve(b)) : Eigen::VectorXd();
    st.R.AssignFromLowerTriangular(L, d);
    st.g = -b;  // = -R^T d (eq. 29), exactly so when undamped.
    st.objective_lin = 0.0;
    for (int f = 0; f < m; ++f) st.objective_lin += st.factor_objective[f];
    u.rows_touched = n;
    u.factor_time_s = t_factor.ElapsedSeconds();
  } else {
    // 2. Fold the new factors' rows W into R and d by Givens rotations and
    // update the gradient, g_bar = (g; 0) + W^T r_new (eq. 27).
    Timer t_lin;
    std::vector<double> r;
    std::vector<std::vector<double>> J;
    std::vector<SparseRow> rows;
    std::vector<double> rhs;
    for (int f = first_new_factor; f < m; ++f) {
      if (!linearize(f, st.x_lin.data(), &r, &J)) {
        return fail("factor " + std::to_string(f) + " is undefined or not finite at the linearization point");
      }
      st.objective_lin += problem_.FactorObjective(f, st.x_lin.data());
      const Factor& factor = problem_.factor(f);
      const int k = factor.residual_dim();
      // Blocks sorted by their column in R, so each row's indices increase.
      std::vector<int> blocks;
      for (size_t j = 0; j < factor.variables().size(); ++j) {
        if (!problem_.IsConstant(factor.variables()[j])) blocks.push_back(static_cast<int>(j));
      }
      std::sort(blocks.begin(), blocks.end(), [&](int a, int b) {
        return st.col_start[factor.variables()[a]] < st.col_start[factor.variables()[b]];
      });
      for (int row = 0; row < k; ++row) {
        SparseRow w;
        for (int j : blocks) {
          const int v = factor.variables()[j];
          const int dv = problem_.dim(v);
          for (int i = 0; i < dv; ++i) {
            w.cols.push_back(st.col_start[v] + i);
            w.values.push_back(J[j][row * dv + i]);
            st.g[st.col_start[v] + i] += J[j][row * dv + i] * r[row];
          }
        }
        rows.push_back(std::move(w));
        rhs.push_back(-r[row]);
      }
    }
    if (options_.regularization > 0.0 && added_cols > 0) {
      std::vector<double> column_sq(added_cols, 0.0);
      const int first_new_col = n - added_cols;
      for (const SparseRow& w : rows) {
        for (size_t k = 0; k < w.cols.size(); ++k) {
          if (w.cols[k] >= first_new_col) column_sq[w.cols[k] - first_new_col] += w.values[k] * w.values[k];
        }
      }
      for (int i = 0; i < added_cols; ++i) {
        if (column_sq[i] > 0.0) {
          rows.push_back(SparseRow{{first_new_col + i}, {std::sqrt(options_.regularization * column_sq[i])}});
          rhs.push_back(0.0);
        }
      }
    }
    u.linearize_time_s = t_lin.ElapsedSeconds();
    Timer t_factor;
    for (size_t i = 0; i < rows.size(); ++i) u.rows_touched += st.R.AddRow(rows[i], rhs[i]);
    u.factor_time_s = t_factor.ElapsedSeconds();
  }
  u.r_nonzeros = st.R.nonzeros();

  // 4. The step: h_gn from R h = d; alpha = |g|^2 / |R g|^2 (eq. 30); dog-leg.
  Timer t_solve;
  // The trust-region metric: h = s .* h~ (s = 1 without Jacobian scaling).
  Eigen::VectorXd scale = Eigen::VectorXd::Ones(n);
  if (options_.jacobian_scaling) {
    const std::vector<double>& column_sq = st.R.column_squared_norms();
    for (int i = 0; i < n; ++i) scale[i] = 1.0 / (1.0 + std::sqrt(column_sq[i]));
  }
  // Steepest descent in the scaled variables: h~_sd = -alpha s.*g, i.e.
  // h_sd = -alpha q with q = s.*s.*g, alpha = |s.*g|^2 / |R q|^2 (eq. 30).
  const Eigen::VectorXd q = scale.cwiseProduct(scale).cwiseProduct(st.g);
  // The two passes over R are independent: with two threads R q (RISE only)
  // runs beside the back-substitution.
  Eigen::VectorXd h_gn, Rq;
  ParallelFor(rise ? 2 : 1, threads, [&](int begin, int end, int) {
    for (int task = begin; task < end; ++task) {
      if (task == 0) h_gn = st.R.Solve();
      else Rq = st.R.Multiply(q);
    }
  });
  const double ratio = st.R.DiagonalRatio();
  const bool singular = !(ratio > options_.singular_tolerance) || !AllFinite(h_gn);
  Eigen::VectorXd h;
  // h = a h_sd + b h_gn, so R h = -a alpha R q + b d needs no third pass.
  double a = 0.0, b = 1.0, alpha = 0.0;
  if (!rise) {
    if (singular) {
      const int zero = st.R.FirstZeroDiagonal();
      return fail("early termination: R is singular (min |R_ii| / |R e_i| = " + Format(ratio) +
                  (zero >= 0 ? ", zero diagonal at column " + std::to_string(zero) : std::string()) +
                  "): rank-deficient Jacobian");
    }
    h = h_gn;
    u.step_kind = StepKind::kGaussNewton;
    u.step_norm = h.norm();
  } else {
    alpha = SteepestDescentScale(scale.cwiseProduct(st.g).squaredNorm(), Rq.squaredNorm());
    const Eigen::VectorXd h_sd_scaled = -alpha * scale.cwiseProduct(st.g);
    const double sd_norm = h_sd_scaled.norm();
    Eigen::VectorXd h_scaled;
    if (singular) {
      // No Gauss-Newton step: fall back to the Cauchy point along -g.
      a = sd_norm > st.radius ? st.radius / sd_norm : 1.0;
      b = 0.0;
      h_scaled = a * h_sd_scaled;
      u.step_kind = StepKind::kSteepestDescent;
      u.message = "R is singular (min |R_ii| / |R e_i| = " + Format(ratio) + "): steepest-descent step";
      summary_.warnings.push_back("update " + std::to_string(u.update) + ": " + u.message);
    } else {
      DogLegStep step = ComputeDogLegStep(h_gn.cwiseQuotient(scale), h_sd_scaled, st.radius);
      u.step_kind = step.kind;
      if (step.kind == StepKind::kSteepestDescent) {
        a = sd_norm > 0.0 ? step.h.norm() / sd_norm : 0.0;
        b = 0.0;
      } else if (step.kind == StepKind::kBlend) {
        a = 1.0 - step.beta;
        b = step.beta;
      }
      h_scaled = std::move(step.h);
    }
    u.step_norm = h_scaled.norm();
    h = scale.cwiseProduct(h_scaled);
  }
  // Exact model reduction L(0) - L(h) = |d|^2 - |d - R h|^2 = 2 d.Rh - |Rh|^2.
  Eigen::VectorXd Rh = b * st.R.d();
  if (a != 0.0) Rh -= (a * alpha) * Rq;
  const double predicted = 2.0 * st.R.d().dot(Rh) - Rh.squaredNorm();
  std::vector<double> proposed = st.x_lin;
  for (int v = 0; v < n_vars; ++v) {
    if (st.col_start[v] < 0 || problem_.IsConstant(v)) continue;
    const int off = problem_.parameter_offset(v);
    Problem::Plus(problem_.manifold(v), problem_.dim(v), st.x_lin.data() + off, h.data() + st.col_start[v],
                  proposed.data() + off);
  }
  u.solve_time_s = t_solve.ElapsedSeconds();

  // 5. The true objective at the proposal: only factors whose variables moved
  // (or that are new) are evaluated again.
  Timer t_eval;
  std::vector<char> moved(n_vars, 0);
  bool finite = true;
  for (int v = 0; v < n_vars; ++v) {
    const int off = problem_.parameter_offset(v);
    for (int i = 0; i < problem_.dim(v); ++i) {
      if (!std::isfinite(proposed[off + i])) finite = false;
      if (proposed[off + i] != estimate[off + i]) moved[v] = 1;
    }
  }
  std::vector<double> trial(m);
  const int chunks = NumChunks(m, threads);
  std::vector<double> partial(chunks, 0.0);
  ParallelFor(m, threads, [&](int begin, int end, int thread) {
    double sum = 0.0;
    for (int f = begin; f < end; ++f) {
      bool reuse = st.factor_valid[f] != 0;
      for (int v : problem_.factor(f).variables()) reuse = reuse && !moved[v];
      trial[f] = reuse ? st.factor_objective[f] : problem_.FactorObjective(f, proposed.data());
      sum += trial[f];
    }
    partial[thread] = sum;
  });
  double objective_proposed = 0.0;
  for (double p : partial) objective_proposed += p;
  const double actual = st.objective_lin - objective_proposed;
  u.rho = GainRatio(actual, predicted);
  u.evaluate_time_s = t_eval.ElapsedSeconds();

  if (!rise) {
    if (!finite || !std::isfinite(objective_proposed)) {
      return fail("early termination: the Gauss-Newton step made the estimate non-finite");
    }
    u.accepted = true;
  } else {
    u.accepted = finite && u.rho > 0.0;  // Algorithm 4, line 20.
    st.radius = std::min(UpdateTrustRadius(u.rho, u.step_norm, st.radius), options_.max_radius);
    u.radius = st.radius;
  }
  if (u.accepted) {
    problem_.set_parameters(proposed);
    st.h_accepted = h;
    st.factor_objective.swap(trial);
    std::fill(st.factor_valid.begin(), st.factor_valid.end(), 1);
    objective_ = objective_proposed;
  } else {
    // Keep the last accepted estimate (new variables at their initial
    // values); only the new factors have no cached objective there yet.
    Timer t_reval;
    double sum = 0.0;
    for (int f = 0; f < m; ++f) {
      if (!st.factor_valid[f]) {
        st.factor_objective[f] = problem_.FactorObjective(f, estimate.data());
        st.factor_valid[f] = 1;
      }
      sum += st.factor_objective[f];
    }
    objective_ = sum;
    u.evaluate_time_s += t_reval.ElapsedSeconds();
  }
  if (!std::isfinite(objective_)) return fail("the objective is not finite at the estimate");
  u.objective = objective_;
  u.time_s = total.ElapsedSeconds();

  IterationRecord rec;
  rec.iteration = u.update;
  rec.cost = 0.5 * objective_;
  rec.cost_change = u.accepted ? 0.5 * actual : 0.0;
  rec.gradient_max_norm = n > 0 ? st.g.cwiseAbs().maxCoeff() : 0.0;
  rec.step_norm = u.step_norm;
  rec.radius = u.radius;
  rec.rho = u.rho;
  rec.accepted = u.accepted;
  rec.step_kind = u.step_kind;
  rec.iteration_time_s = u.time_s;
  summary_.total_time_s += u.time_s;
  rec.cumulative_time_s = summary_.total_time_s;
  if (summary_.iterations == 0) summary_.initial_cost = 0.5 * st.objective_lin;
  summary_.iterations = u.update;
  summary_.accepted_steps += u.accepted ? 1 : 0;
  summary_.linear_solves += 1;
  summary_.final_cost = 0.5 * objective_;
  summary_.linearize_time_s += u.linearize_time_s;
  summary_.linear_solve_time_s += u.factor_time_s + u.solve_time_s;
  summary_.evaluate_time_s += u.evaluate_time_s;
  summary_.message = std::to_string(u.update) + " updates, last step " + (u.accepted ? "accepted" : "rejected");
  summary_.records.push_back(rec);
  updates_.push_back(u);
  return u;
}

bool RelinearizeUntilConverged(IncrementalSolver* solver, int max_steps, double tolerance,
                               const std::function<UpdateSummary()>& step) {
  for (int i = 0; i < max_steps && !solver->failed(); ++i) {
    const double before = solver->objective();
    const UpdateSummary u = step();
    if (u.failed) return false;
    // An exact fit (S = 0) cannot decrease further, accepted step or not.
    if ((u.accepted && before - solver->objective() <= tolerance * before) || solver->objective() == 0.0) return true;
  }
  return false;
}

}  // namespace rise
