// SPDX-License-Identifier: BSD-3-Clause
// IncrementalSolver's data and linearization phases (Algorithm 4, lines 1-12):
// new columns, folded rows, fluid and full relinearization; the step is in
// incremental_step.cc, the proposal and acceptance in incremental_proposal.cc.
#include "rise/solve/incremental.h"

#include <algorithm>
#include <cmath>

#include "incremental_state.h"
#include "rise/core/check.h"
#include "rise/core/parallel.h"
#include "rise/core/timer.h"
#include "rise/solve/trust_region.h"

namespace rise {

namespace {

// Above this fraction of the map's points in the local set, the step is global.
constexpr double kMaxLocalPointFraction = 0.5;

// Every free variable: a global step from the estimate frees them all.
void ListEveryVariable(const Problem& problem, const internal::IncrementalSystem& sys, std::vector<int>* roots,
                       std::vector<int>* points) {
  roots->clear();
  points->clear();
  const SchurSquareRootFactor& F = *sys.schur();
  for (int v = 0; v < problem.num_variables(); ++v) {
    const int index = sys.schur_index(v);
    if (index < 0) continue;
    (F.eliminated(index) ? points : roots)->push_back(v);
  }
}

}  // namespace

IncrementalSolver::IncrementalSolver(const IncrementalOptions& options)
    : options_(options), options_status_(options.Validate()), state_(std::make_unique<State>()) {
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
  if (!options_status_.ok()) {
    // The failed state Update already refuses from, as a batch solver's
    // Summary reports invalid options.
    failed_ = true;
    state_->failure = "invalid options: " + options_status_.message();
    summary_.termination = TerminationType::kFailure;
    summary_.message = state_->failure;
  }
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
  if (state_->system) state_->system->set_regularization(regularization);
}

double IncrementalSolver::factor_objective(int factor) const {
  RISE_CHECK(factor >= 0 && factor < state_->known_factors) << "factor " << factor << " is not incorporated yet";
  return state_->factor_objective[factor];
}

int IncrementalSolver::last_moved(int variable) const {
  RISE_CHECK(variable >= 0 && variable < problem_.num_variables()) << variable;
  return variable < static_cast<int>(state_->last_moved.size()) ? state_->last_moved[variable] : state_->updates + 1;
}

IncrementalFactorization IncrementalSolver::factorization() const {
  return state_->system ? state_->system->kind() : IncrementalFactorization::kAuto;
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
  st.last_moved[variable] = st.updates;
  if (st.system && st.system->fluid()) {
    st.marked[variable] = 1;
  } else {
    st.moved_by_caller = true;
  }
}

Status IncrementalSolver::RemoveFactor(int factor) {
  State& st = *state_;
  if (factor < 0 || factor >= problem_.num_factors()) {
    return Status::InvalidArgument("IncrementalSolver::RemoveFactor: no factor " + std::to_string(factor) + " (" +
                                   std::to_string(problem_.num_factors()) + " factors)");
  }
  if (problem_.IsRemoved(factor)) {
    return Status::InvalidArgument("IncrementalSolver::RemoveFactor: " + problem_.FactorDescription(factor) +
                                   " was already removed");
  }
  problem_.RemoveFactor(factor);
  if (factor >= st.known_factors) {
    // Staged: it enters as zero rows, which only the Schur factor can hold
    // (it takes them out again); a row-sparse R is rebuilt without it.
    if (!st.system || !st.system->fluid()) st.stale = true;
    return Status::Ok();
  }
  objective_ -= st.factor_objective[factor];
  st.objective_lin -= st.factor_objective_lin[factor];
  st.factor_objective[factor] = 0.0;
  st.factor_objective_lin[factor] = 0.0;
  st.factor_valid[factor] = 1;
  st.residual_rows -= problem_.factor(factor).residual_dim();
  if (problem_.kernel(factor).type != LossType::kNone) --st.robust_factors;
  if (st.system && st.system->fluid()) {
    st.removed.push_back(factor);
  } else {
    st.stale = true;  // Givens rotations cannot take rows out of the row-sparse R.
  }
  return Status::Ok();
}

UpdateSummary IncrementalSolver::Update() { return Step(false); }
UpdateSummary IncrementalSolver::Relinearize() { return Step(true); }

UpdateSummary IncrementalSolver::Fail(const std::string& message, UpdateSummary u) {
  failed_ = true;
  state_->failure = message;
  u.failed = true;
  u.accepted = false;
  u.message = message;
  u.objective = objective_;
  summary_.termination = TerminationType::kFailure;
  summary_.message = "update " + std::to_string(u.update) + ": " + message;
  if (summary_.iterations <= 0) {
    // Nothing recorded: the estimate is still the initial one.
    summary_.iterations = 0;
    summary_.initial_cost = 0.5 * problem_.Objective(options_.num_threads);
    summary_.final_cost = summary_.initial_cost;
  }
  summary_.total_time_s += u.time_s;
  updates_.push_back(u);
  return u;
}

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
  auto fail = [&](const std::string& message) {
    u.time_s = total.ElapsedSeconds();
    return Fail(message, u);
  };

  EnsureSystem();
  AddNewColumns(&u);
  // Local steps start from the estimate, and so do global ones once a local
  // step has moved it: a dog-leg from x_lin would measure Delta from where
  // the local steps left.
  const bool local_planned = PlanLocalStep();
  std::vector<int> relinearize_variables, relinearize_factors;
  u.relinearized = PlanRelinearization(force_relinearize, &relinearize_variables, &relinearize_factors);
  const bool local = local_planned && !u.relinearized;
  if (local && !st.local_all) st.system->DeferRoot();
  const Status linear = u.relinearized ? RelinearizeAll(&u)
                                       : FoldAndRelinearize(relinearize_variables, relinearize_factors, &u);
  if (!linear.ok()) return fail(linear.message());
  if (u.damped) summary_.warnings.push_back("update " + std::to_string(u.update) + ": " + u.message);
  u.r_nonzeros = st.system->factor().nonzeros();

  Proposal& p = st.proposal;
  p.finite = true;
  p.local = false;
  p.from_estimate = false;
  bool stepped_locally = false;
  if (local && !st.local_all) {
    if (Status s = ComputeLocalStep(&p, &u, &stepped_locally); !s.ok()) return fail(s.message());
  }
  if (!stepped_locally) {
    // A local model that could not be built (singular on its cameras) gives
    // way to a global step, from the estimate as every step is then.
    const bool from_estimate = local;
    if (!from_estimate) {
      st.local_roots.clear();
      st.local_points.clear();
    } else if (!st.local_all) {
      ListEveryVariable(problem_, *st.system, &st.local_roots, &st.local_points);
      st.local_all = true;
    }
    if (Status s = st.system->EnsureFactored(problem_, &u); !s.ok()) return fail(s.message());
    Status s = from_estimate ? ComputeStepFromEstimate(&p, &u) : ComputeStep(&p, &u);
    if (!s.ok()) return fail(s.message());
  }
  EvaluateProposal(&p, &u);
  if (Status s = Conclude(&p, &u); !s.ok()) return fail(s.message());
  u.time_s = total.ElapsedSeconds();
  Record(p, &u);
  return u;
}

void IncrementalSolver::EnsureSystem() {
  State& st = *state_;
  if (st.system) return;
  internal::SystemSettings settings;
  settings.regularization = options_.regularization;
  settings.damp_on_failure = internal::PolicyOf(options_.method).tolerate_singular;
  settings.damping_start = options_.damping_start;
  settings.damping_max = options_.damping_max;
  settings.ordering = options_.ordering;
  settings.num_threads = options_.num_threads;
  st.system = internal::ChooseFactorization(problem_, options_.factorization) == IncrementalFactorization::kSchur
                  ? internal::MakeSchurSystem(settings)
                  : internal::MakeRowSparseSystem(settings);
}

// Phase 1: new variables get columns at the end of the ordering, zero step,
// and their initial value as linearization point.
void IncrementalSolver::AddNewColumns(UpdateSummary* u) {
  State& st = *state_;
  const int n_vars = problem_.num_variables();
  st.factor_arrival.resize(problem_.num_factors(), st.updates);
  const int old_n = st.system->size();
  st.system->AddVariables(problem_, st.known_variables, n_vars);
  const int n = st.system->size();
  st.new_columns = n - old_n;
  st.delta.conservativeResize(n);
  st.delta.tail(st.new_columns).setZero();
  st.scale.conservativeResize(n);
  st.scale.tail(st.new_columns).setOnes();
  const std::vector<double>& estimate = problem_.parameters();
  const size_t old_size = st.x_lin.size();
  st.x_lin.resize(estimate.size());
  std::copy(estimate.begin() + static_cast<long>(old_size), estimate.end(), st.x_lin.begin() + static_cast<long>(old_size));
  st.marked.resize(n_vars, 0);
  st.last_moved.resize(n_vars, st.updates);
  if (const SchurSquareRootFactor* F = st.system->schur()) {
    // A known variable's place in the factor never changes (SetConstant
    // takes staged variables only).
    st.schur_kind.resize(n_vars, internal::kNotInSchur);
    for (int v = st.known_variables; v < n_vars; ++v) {
      const int i = st.system->schur_index(v);
      st.schur_kind[v] = i < 0 ? internal::kNotInSchur : F->eliminated(i) ? internal::kSchurPoint : internal::kSchurRoot;
    }
  }
  st.first_new_variable = st.known_variables;
  st.known_variables = n_vars;

  const int m = problem_.num_factors();
  st.factor_objective.resize(m, 0.0);
  st.factor_valid.resize(m, 0);
  st.factor_objective_lin.resize(m, 0.0);
  st.stamp.resize(m, 0);
  st.first_new_factor = st.known_factors;
  for (int f = st.first_new_factor; f < m; ++f) {
    if (problem_.IsRemoved(f)) continue;
    st.residual_rows += problem_.factor(f).residual_dim();
    if (problem_.kernel(f).type != LossType::kNone) ++st.robust_factors;
  }
  st.known_factors = m;
  (void)u;
}

// Policy: the new root variables (cameras), the local_cameras older ones
// sharing the most points with the new factors' points (ties: the newer),
// and every point that any of them, or a new factor, touches. Global every
// global_step_every updates, when that would free every root variable or
// more than half the points anyway, or when nothing is new.
bool IncrementalSolver::PlanLocalStep() {
  State& st = *state_;
  st.local_roots.clear();
  st.local_points.clear();
  const internal::IncrementalSystem& sys = *st.system;
  const SchurSquareRootFactor* F = sys.schur();
  if (options_.local_cameras <= 0 || F == nullptr) return false;
  const int m = problem_.num_factors();
  const int n_vars = problem_.num_variables();
  const std::vector<char>& kind = st.schur_kind;
  auto eliminated = [&](int v) { return kind[v] == internal::kSchurPoint; };
  auto root = [&](int v) { return kind[v] == internal::kSchurRoot; };
  for (int v = st.first_new_variable; v < n_vars; ++v) {
    if (root(v)) st.local_roots.push_back(v);
  }
  st.shared.resize(n_vars, 0);
  st.variable_stamp.resize(n_vars, 0);
  std::vector<int> candidates;
  ++st.stamp_value;
  bool any_new = false;
  for (int f = st.first_new_factor; f < m; ++f) {
    if (problem_.IsRemoved(f)) continue;
    any_new = true;
    for (int v : problem_.factor_variables(f)) {
      if (root(v) && v < st.first_new_variable) {
        if (st.shared[v]++ == 0) candidates.push_back(v);
      }
      if (!eliminated(v) || st.variable_stamp[v] == st.stamp_value) continue;
      st.variable_stamp[v] = st.stamp_value;
      st.local_points.push_back(v);
      for (int g : problem_.factors_of(v)) {
        if (g >= st.first_new_factor || problem_.IsRemoved(g)) continue;
        for (int c : problem_.factor_variables(g)) {
          if (root(c) && c < st.first_new_variable && st.shared[c]++ == 0) candidates.push_back(c);
        }
      }
    }
  }
  const int keep = std::min<int>(options_.local_cameras, static_cast<int>(candidates.size()));
  std::partial_sort(candidates.begin(), candidates.begin() + keep, candidates.end(), [&](int a, int b) {
    return st.shared[a] != st.shared[b] ? st.shared[a] > st.shared[b] : a > b;
  });
  for (int c : candidates) st.shared[c] = 0;
  st.local_roots.insert(st.local_roots.end(), candidates.begin(), candidates.begin() + keep);
  const int roots_total = F->num_variables() - F->num_points();
  const bool global = st.updates % options_.global_step_every == 0;
  // Every point a freed root variable sees: its rows change with the step.
  // A local step over a good part of the map costs what a global one does
  // (its passes are over the same points, and more of them): dubrovnik-16's
  // cameras each see thousands of its points.
  const size_t most = static_cast<size_t>(kMaxLocalPointFraction * F->num_points());
  bool large = global || !any_new || st.local_roots.empty() || static_cast<int>(st.local_roots.size()) >= roots_total;
  for (size_t i = 0; i < st.local_roots.size() && !large; ++i) {
    for (int f : problem_.factors_of(st.local_roots[i])) {
      if (problem_.IsRemoved(f)) continue;
      for (int v : problem_.factor_variables(f)) {
        if (eliminated(v) && st.variable_stamp[v] != st.stamp_value) {
          st.variable_stamp[v] = st.stamp_value;
          st.local_points.push_back(v);
        }
      }
    }
    large = st.local_points.size() > most;
  }
  if (large) {
    st.local_roots.clear();
    st.local_points.clear();
    st.local_all = true;
    // From x_lin (ComputeStep) until a local step leaves delta where Delta
    // no longer measures from x_lin; then from the estimate, on everything.
    if (!st.stepped_locally) return false;
    ListEveryVariable(problem_, sys, &st.local_roots, &st.local_points);
    return !st.local_roots.empty();
  }
  st.local_all = false;
  return true;
}

// Policy: a full relinearization when forced, periodic, after a caller moved
// variables a row-sparse R cannot relinearize alone, or when fluid
// relinearization would touch most factors; otherwise (kSchur) the
// variables whose accumulated step passed their threshold, and their factors.
bool IncrementalSolver::PlanRelinearization(bool force, std::vector<int>* variables, std::vector<int>* factors) {
  State& st = *state_;
  const bool periodic = options_.relinearize_every > 0 && st.updates % options_.relinearize_every == 0;
  const bool reorder = st.system->OrderingStale(options_.reorder_work_ratio);
  const bool full = force || periodic || reorder || st.moved_by_caller || st.stale || st.model_stale;
  st.moved_by_caller = false;
  st.stale = false;
  st.model_stale = false;
  if (full || !st.system->fluid()) {
    st.removed.clear();  // a rebuild reads every factor, removed ones as zero rows.
    return full;
  }
  ++st.stamp_value;
  // Removed factors are refolded as zero rows: their points are eliminated again.
  for (int f : st.removed) {
    if (st.stamp[f] != st.stamp_value) st.stamp[f] = st.stamp_value, factors->push_back(f);
  }
  st.removed.clear();
  for (int v = 0; v < st.first_new_variable; ++v) {
    const int col = st.system->column(v);
    if (col < 0) continue;
    bool relinearize = st.marked[v] != 0;
    const double tau = options_.relinearize_threshold.For(problem_.role(v));
    // |delta_i| / s_i is the change of all its factors' whitened residuals
    // together; over sqrt(its factors) it is their RMS change, which decides
    // how stale a linearization is, so that one threshold fits a camera seen
    // 600 times and a point seen 3 times.
    const double per_factor = 1.0 / std::sqrt(std::max<double>(1.0, problem_.factors_of(v).size()));
    for (int i = 0; i < problem_.dim(v) && !relinearize; ++i) {
      const double step = std::abs(st.delta[col + i]) / st.scale[col + i] * per_factor;
      relinearize = tau == 0.0 ? step > 0.0 : step > tau;
    }
    if (!relinearize) continue;
    variables->push_back(v);
    for (int f : problem_.factors_of(v)) {
      if (f < st.first_new_factor && st.stamp[f] != st.stamp_value) {
        st.stamp[f] = st.stamp_value;
        factors->push_back(f);
      }
    }
  }
  if (static_cast<double>(factors->size()) > options_.full_relinearization_fraction * problem_.num_factors()) {
    variables->clear();
    factors->clear();
    return true;
  }
  std::sort(factors->begin(), factors->end());
  return false;
}

// Phase 3 (Algorithm 4, lines 4-7): every factor at the current estimate,
// R and d from scratch (the row-sparse system also reorders).
Status IncrementalSolver::RelinearizeAll(UpdateSummary* u) {
  State& st = *state_;
  Timer t_lin;
  const int m = problem_.num_factors();
  st.x_lin = problem_.parameters();
  st.delta.setZero();
  st.stepped_locally = false;
  std::fill(st.marked.begin(), st.marked.end(), 0);
  std::vector<int>& ids = st.ids;
  ids.resize(m);
  for (int f = 0; f < m; ++f) ids[f] = f;
  internal::LinearizedFactors& all = st.rows;
  Status status = internal::LinearizeFactors(problem_, ids, st.x_lin.data(), options_.robustification, true,
                                             options_.num_threads, &all);
  if (!status.ok()) return status;
  objective_ = 0.0;  // the running sum over the factors known before this update, at the estimate (= x_lin).
  for (int f = 0; f < m; ++f) {
    st.factor_objective[f] = all.objective[f];
    st.factor_objective_lin[f] = all.objective[f];
    st.factor_valid[f] = 1;
    if (f < st.first_new_factor) objective_ += all.objective[f];
  }
  u->linearize_time_s = t_lin.ElapsedSeconds();
  // The variables that the factors of the last ordering_window updates
  // touch go last: the next updates' rows (odometry, loop closures to places
  // recently seen) land there, so their Givens paths stay short.
  std::vector<int>& recent = st.recent;
  recent.clear();
  ++st.stamp_value;
  st.variable_stamp.resize(problem_.num_variables(), 0);
  for (int f = m - 1; f >= 0 && st.factor_arrival[f] > st.updates - options_.ordering_window; --f) {
    for (int v : problem_.factor(f).variables()) {
      if (st.variable_stamp[v] != st.stamp_value) st.variable_stamp[v] = st.stamp_value, recent.push_back(v);
    }
  }
  status = st.system->Rebuild(problem_, all, recent, u);
  if (!status.ok()) return status;
  st.objective_lin = 0.0;
  for (int f = 0; f < m; ++f) st.objective_lin += st.factor_objective[f];
  for (int v = 0; v < problem_.num_variables(); ++v) u->variables_relinearized += problem_.IsConstant(v) ? 0 : 1;
  u->factors_linearized = m;
  return Status::Ok();
}

// Phase 2 (Algorithm 4, lines 9-12) with fluid relinearization: the new
// factors, and the factors of variables whose linearization point moves to
// the estimate, are linearized and folded into R and d.
Status IncrementalSolver::FoldAndRelinearize(const std::vector<int>& variables, const std::vector<int>& factors,
                                             UpdateSummary* u) {
  State& st = *state_;
  Timer t_lin;
  const int m = problem_.num_factors();
  for (int v : variables) {
    const int off = problem_.parameter_offset(v);
    std::copy_n(problem_.values(v), problem_.dim(v), st.x_lin.data() + off);
    st.delta.segment(st.system->column(v), problem_.dim(v)).setZero();
    st.marked[v] = 0;
  }
  std::vector<int>& ids = st.ids;
  ids = factors;
  for (int f = st.first_new_factor; f < m; ++f) ids.push_back(f);
  internal::LinearizedFactors& rows = st.rows;
  // The row-sparse system keeps iSAM 1's bookkeeping: a new factor's S at x_lin by a second evaluation.
  Status status = internal::LinearizeFactors(problem_, ids, st.x_lin.data(), options_.robustification,
                                             st.system->fluid(), options_.num_threads, &rows);
  if (!status.ok()) return status;
  for (int i = 0; i < rows.size(); ++i) {
    const int f = rows.ids[i];
    st.objective_lin += f >= st.first_new_factor ? rows.objective[i] : rows.objective[i] - st.factor_objective_lin[f];
    st.factor_objective_lin[f] = rows.objective[i];
  }
  u->linearize_time_s = t_lin.ElapsedSeconds();
  status = st.system->Fold(problem_, rows, st.first_new_factor, st.new_columns, u);
  if (!status.ok()) return status;
  u->variables_relinearized = static_cast<int>(variables.size());
  u->factors_linearized = rows.size();
  return Status::Ok();
}

}  // namespace rise
