// SPDX-License-Identifier: BSD-3-Clause
// IncrementalSolver's proposal phases (Algorithm 4, lines 17-24): the
// objective at the proposal and its gain ratio, acceptance and the trust
// region, and the record of the update. The step they evaluate is computed in
// incremental_step.cc.
#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "incremental_state.h"
#include "rise/core/parallel.h"
#include "rise/core/timer.h"
#include "rise/solve/trust_region.h"

namespace rise {

using internal::MethodPolicy;
using internal::PolicyOf;

// Phase 5 (Algorithm 4, lines 17-18): the proposal and its gain ratio. Only
// factors whose variables moved (or that are new) are evaluated again; with
// a wildfire threshold (kSchur) a variable whose step barely changed keeps
// its estimate, and the model reduction is that of the step taken.
void IncrementalSolver::EvaluateProposal(Proposal* p, UpdateSummary* u) {
  State& st = *state_;
  Timer t_eval;
  const int n_vars = problem_.num_variables();
  const int m = problem_.num_factors();
  const std::vector<double>& estimate = problem_.parameters();
  const VariableThresholds& tau = options_.wildfire_threshold;
  const bool wildfire = st.system->fluid() && (tau.point > 0.0 || tau.other > 0.0 || tau.intrinsics > 0.0);
  p->moved.assign(n_vars, 0);
  p->moved_variables.clear();
  // A local step's h equals delta outside its variables: only they can move.
  auto for_each_stepped = [&](auto&& visit) {
    if (p->local) {
      for (int v : st.local_roots) visit(v);
      for (int v : st.local_points) visit(v);
    } else {
      for (int v = 0; v < n_vars; ++v) visit(v);
    }
  };
  p->taken_where_moved = wildfire;
  if (!wildfire) {
    // The estimate is x_lin [+] delta: a variable whose step equals delta
    // (after a partial back-substitution, most of them) stays where it is.
    p->proposed = estimate;
    p->h_taken = p->h;
    for_each_stepped([&](int v) {
      const int col = st.system->column(v);
      if (col < 0 || problem_.IsConstant(v)) return;
      bool same = true;
      for (int i = 0; i < problem_.dim(v) && same; ++i) same = p->h[col + i] == st.delta[col + i];
      if (same) return;
      const int off = problem_.parameter_offset(v);
      Problem::Plus(problem_.manifold(v), problem_.dim(v), st.x_lin.data() + off, p->h.data() + col,
                    p->proposed.data() + off);
      for (int i = 0; i < problem_.dim(v); ++i) {
        if (!std::isfinite(p->proposed[off + i])) p->finite = false;
        if (p->proposed[off + i] != estimate[off + i]) p->moved[v] = 1;
      }
      if (p->moved[v]) p->moved_variables.push_back(v);
    });
  } else {
    p->proposed = estimate;
    p->h_taken = st.delta;
    bool held_back = false;
    for_each_stepped([&](int v) {
      const int col = st.system->column(v);
      if (col < 0) return;
      const double t = tau.For(problem_.role(v));
      double change = 0.0;
      for (int i = 0; i < problem_.dim(v); ++i) {
        change = std::max(change, std::abs(p->h[col + i] - st.delta[col + i]) / p->scale[col + i]);
      }
      if (!(change > t) && !(t == 0.0 && change > 0.0) && std::isfinite(change)) {
        held_back = held_back || change > 0.0;
        return;
      }
      const int off = problem_.parameter_offset(v);
      Problem::Plus(problem_.manifold(v), problem_.dim(v), st.x_lin.data() + off, p->h.data() + col,
                    p->proposed.data() + off);
      p->h_taken.segment(col, problem_.dim(v)) = p->h.segment(col, problem_.dim(v));
      p->moved[v] = 1;
      p->moved_variables.push_back(v);
      for (int i = 0; i < problem_.dim(v); ++i) {
        if (!std::isfinite(p->proposed[off + i])) p->finite = false;
      }
    });
    if (held_back && p->local) {
      // The local model's reduction for the step taken.
      const SchurSquareRootFactor::LocalModel& lm = p->model;
      Eigen::VectorXd s(lm.b.size());
      for (int i = 0; i < s.size(); ++i) s[i] = p->h_taken[p->local_columns[i]] - st.delta[p->local_columns[i]];
      p->predicted = 2.0 * lm.b.dot(s) - st.system->schur()->LocalSquaredNorm(lm, s);
    } else if (held_back && p->from_estimate) {
      const SquareRootInformation& R = st.system->factor();
      const Eigen::VectorXd Rs = p->Rs - R.Multiply(p->h - p->h_taken);
      p->predicted = 2.0 * p->b.dot(p->h_taken - st.delta) - Rs.squaredNorm();
    } else if (held_back) {
      // L(0) - L(h) = 2 d.Rh - |Rh|^2 for the step actually taken. h and
      // h_taken differ only on held-back variables (in BA mostly points, each
      // its own block of R), so R h_taken = R h - R (h - h_taken) costs a
      // product with a sparse vector, not a pass over all of R.
      const SquareRootInformation& R = st.system->factor();
      const Eigen::VectorXd Rh = p->Rh - R.Multiply(p->h - p->h_taken);
      p->predicted = 2.0 * R.d().dot(Rh) - Rh.squaredNorm();
    }
  }
  u->variables_moved = static_cast<int>(p->moved_variables.size());
  // Only the factors of moved variables, and those not yet evaluated at the
  // estimate (new ones), are evaluated at the proposal; the rest keep theirs.
  std::vector<int>& eval = p->evaluate;
  eval.clear();
  ++st.stamp_value;
  const int live = m - problem_.num_removed_factors();
  int live_stamped = 0;
  // Only this update's new factors lack S_f at the estimate: every update
  // (and a relinearization, a batch refinement) leaves the others valid.
  for (int f = st.first_new_factor; f < m; ++f) {
    if (!st.factor_valid[f]) st.stamp[f] = st.stamp_value, eval.push_back(f), live_stamped += problem_.IsRemoved(f) ? 0 : 1;
  }
  // Cameras and poses first: their long factor lists often cover every
  // factor (in BA each update moves every camera), and then the points'
  // lists, one scattered allocation each, need not be read at all.
  for (int pass = 0; pass < 2 && live_stamped < live; ++pass) {
    const bool points = pass == 1;
    for (size_t k = 0; k < p->moved_variables.size() && live_stamped < live; ++k) {
      const int v = p->moved_variables[k];
      if ((problem_.role(v) == VariableRole::kPoint) != points) continue;
      for (int f : problem_.factors_of(v)) {
        if (st.stamp[f] != st.stamp_value) st.stamp[f] = st.stamp_value, eval.push_back(f), ++live_stamped;
      }
    }
  }
  // Gathered variable by variable, the factors come in no memory order: a
  // camera's observations scatter over the whole point array. Evaluated in
  // id order (BAL: point order), they read factors and points sequentially;
  // when most factors are evaluated, one scan of the stamps yields that order.
  if (eval.size() > static_cast<size_t>(m) / 8) {
    eval.clear();
    for (int f = 0; f < m; ++f) {
      if (st.stamp[f] == st.stamp_value) eval.push_back(f);
    }
  } else {
    std::sort(eval.begin(), eval.end());
  }
  if (p->local || p->from_estimate) {
    // A local step's gain is measured from the estimate: S there needs the
    // new factors' S there too (the rest is cached).
    for (int f = st.first_new_factor; f < m; ++f) {
      if (!st.factor_valid[f]) {
        st.factor_objective[f] = problem_.IsRemoved(f) ? 0.0 : problem_.FactorObjective(f, estimate.data());
        st.factor_valid[f] = 1;
      }
    }
  }
  // S at the estimate over the factors known before this update is a
  // running sum (objective_), and the new factors that have S_f there (the
  // above, or a relinearization's) join it; the evaluated factors change it
  // by what they change, without a pass over every factor.
  double before = objective_;
  for (int f = st.first_new_factor; f < m; ++f) before += st.factor_valid[f] ? st.factor_objective[f] : 0.0;
  p->objective_before = before;
  const int ne = static_cast<int>(eval.size());
  p->trial.resize(ne);
  std::vector<double> change(NumChunks(ne, options_.num_threads), 0.0);
  ParallelFor(ne, options_.num_threads, [&](int begin, int end, int thread) {
    double sum = 0.0;
    for (int k = begin; k < end; ++k) {
      const int f = eval[k];
      p->trial[k] = problem_.FactorObjective(f, p->proposed.data());
      sum += p->trial[k] - (st.factor_valid[f] ? st.factor_objective[f] : 0.0);
    }
    change[thread] = sum;
  });
  p->objective = before;
  for (double c : change) p->objective += c;
  u->factors_evaluated = static_cast<int>(eval.size());
  p->actual = (p->local || p->from_estimate ? p->objective_before : st.objective_lin) - p->objective;
  u->rho = GainRatio(p->actual, p->predicted);
  u->evaluate_time_s = t_eval.ElapsedSeconds();
}

// Phase 6 (Algorithm 4, lines 19-24): accept or keep the last estimate, and
// the trust radius (Algorithm 2).
Status IncrementalSolver::Conclude(Proposal* p, UpdateSummary* u) {
  State& st = *state_;
  const MethodPolicy policy = PolicyOf(options_.method);
  if (!policy.reject) {
    if (!p->finite) return Status::Numerical("early termination: the Gauss-Newton step made the estimate non-finite");
    if (!std::isfinite(p->objective)) {
      // Name the factor: the estimate is finite, the model left its domain.
      size_t k = 0;
      while (k < p->trial.size() && std::isfinite(p->trial[k])) ++k;
      if (k == p->trial.size()) {
        return Status::Numerical("early termination: the objective overflows at the Gauss-Newton step's estimate");
      }
      return Status::Numerical("early termination: " + problem_.FactorDescription(p->evaluate[k]) +
                               " is undefined or not finite at the Gauss-Newton step's estimate");
    }
    u->accepted = true;
  } else {
    u->accepted = p->finite && u->rho > 0.0;  // Algorithm 4, line 20.
    if (p->degenerate && p->finite) {
      // A zero or rounding-level step (an exact fit, or nothing new to fit):
      // its gain ratio measures rounding, so Delta stays.
      u->degenerate_step = true;
      ++st.degenerate_steps;
    } else {
      st.radius = std::min(UpdateTrustRadius(u->rho, u->step_norm, st.radius), options_.max_radius);
    }
    u->radius = st.radius;
  }
  const int m = problem_.num_factors();
  if (u->accepted) {
    if (p->local) st.stepped_locally = true;
    // The proposal differs from the estimate at the moved variables alone,
    // and (wildfire) h_taken from delta there too: a local step copies what
    // it moved, not the whole estimate.
    for (int v : p->moved_variables) {
      std::copy_n(p->proposed.data() + problem_.parameter_offset(v), problem_.dim(v), problem_.mutable_values(v));
    }
    if (p->taken_where_moved) {
      for (int v : p->moved_variables) {
        const int col = st.system->column(v);
        st.delta.segment(col, problem_.dim(v)) = p->h_taken.segment(col, problem_.dim(v));
      }
    } else {
      st.delta = p->h_taken;
    }
    for (size_t k = 0; k < p->evaluate.size(); ++k) {
      st.factor_objective[p->evaluate[k]] = p->trial[k];
      st.factor_valid[p->evaluate[k]] = 1;  // every factor not yet valid was evaluated.
    }
    objective_ = p->objective;
    for (int v : p->moved_variables) st.last_moved[v] = st.updates;
  } else {
    // Keep the last accepted estimate (new variables at their initial
    // values); only the new factors have no cached objective there yet.
    Timer t_reval;
    const std::vector<double>& estimate = problem_.parameters();
    for (int f = st.first_new_factor; f < m; ++f) {
      if (!st.factor_valid[f]) {
        st.factor_objective[f] = problem_.FactorObjective(f, estimate.data());
        st.factor_valid[f] = 1;
      }
      objective_ += st.factor_objective[f];
    }
    u->evaluate_time_s += t_reval.ElapsedSeconds();
  }
  if (!std::isfinite(objective_)) return Status::Numerical("the objective is not finite at the estimate");
  u->objective = objective_;
  if (u->accepted && !p->degenerate && policy.reject && !st.system->fluid() && options_.relinearize_model_error > 0.0 &&
      options_.robustification == Robustification::kSqrtCost && options_.regularization == 0.0 &&
      st.robust_factors == 0) {
    // |r + J h|^2 = |e|^2 + |d - R h|^2 with |r|^2 = S(x_lin) = |e|^2 + |d|^2,
    // so S(x_lin) - predicted is the model's S at the estimate.
    constexpr double kExactFitPerRow = 1e-16;
    const double error = std::abs(p->actual - p->predicted);
    const double floor = kExactFitPerRow * static_cast<double>(st.residual_rows);
    st.model_stale = error > options_.relinearize_model_error * std::max(objective_, floor);
    u->model_stale = st.model_stale;
  }
  return Status::Ok();
}

void IncrementalSolver::Record(const Proposal& p, UpdateSummary* u) {
  State& st = *state_;
  const Eigen::VectorXd& g = st.system->gradient();
  IterationRecord rec;
  rec.iteration = u->update;
  rec.cost = 0.5 * objective_;
  rec.cost_change = u->accepted ? 0.5 * p.actual : 0.0;
  rec.gradient_max_norm = g.size() > 0 ? g.cwiseAbs().maxCoeff() : 0.0;
  rec.step_norm = u->step_norm;
  rec.radius = u->radius;
  rec.rho = u->rho;
  rec.accepted = u->accepted;
  rec.step_kind = u->step_kind;
  rec.iteration_time_s = u->time_s;
  summary_.total_time_s += u->time_s;
  rec.cumulative_time_s = summary_.total_time_s;
  if (summary_.iterations == 0) summary_.initial_cost = 0.5 * st.objective_lin;
  summary_.iterations = u->update;
  summary_.accepted_steps += u->accepted ? 1 : 0;
  summary_.linear_solves += 1;
  summary_.final_cost = 0.5 * objective_;
  summary_.linearize_time_s += u->linearize_time_s;
  summary_.linear_solve_time_s += u->factor_time_s + u->solve_time_s;
  summary_.evaluate_time_s += u->evaluate_time_s;
  summary_.message = std::to_string(u->update) + " updates, last step " + (u->accepted ? "accepted" : "rejected");
  if (st.degenerate_steps > 0) {
    summary_.message += "; " + std::to_string(st.degenerate_steps) + " rounding-level steps left Delta unchanged";
  }
  if (st.radius_floors > 0) {
    summary_.message += "; Delta raised to its floor " + std::to_string(st.radius_floors) + " times";
  }
  summary_.records.push_back(rec);
  updates_.push_back(*u);
}

}  // namespace rise
