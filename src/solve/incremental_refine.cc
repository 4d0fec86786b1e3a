// SPDX-License-Identifier: BSD-3-Clause
// IncrementalSolver after the last data: batch dog-leg iterations over
// every factor (RefineInBatch), in rounds with a prepare step between them
// (RefineInRounds), or RISE's own relinearizations; and the inspector that
// invariant tests read the state through.
#include <algorithm>
#include <functional>

#include "incremental_inspector.h"
#include "rise/core/check.h"
#include "incremental_state.h"
#include "rise/core/parallel.h"
#include "rise/solve/trust_region.h"

namespace rise {

Summary IncrementalSolver::RefineInBatch(const DogLegOptions& options,
                                         const std::function<void(const UpdateSummary&)>& progress) {
  State& st = *state_;
  if (!failed_ && (problem_.num_variables() > st.known_variables || problem_.num_factors() > st.known_factors)) {
    // Staged data joins the batch directly; the linear model is rebuilt at
    // the next update anyway.
    EnsureSystem();
    UpdateSummary absorbed;
    AddNewColumns(&absorbed);
  }
  if (failed_) {
    Summary s;
    s.method = "dogleg";
    s.message = "the incremental solver had failed: " + st.failure;
    return s;
  }
  int free = 0;
  for (int v = 0; v < problem_.num_variables(); ++v) free += problem_.IsConstant(v) ? 0 : 1;
  DogLegOptions o = options;
  o.settings.callback = [&](const IterationRecord& r) {
    UpdateSummary u;
    u.update = ++st.updates;
    u.relinearized = true;
    u.accepted = r.accepted;
    u.rho = r.rho;
    u.radius = r.radius;
    u.step_norm = r.step_norm;
    u.step_kind = r.step_kind;
    u.objective = 2.0 * r.cost;
    u.time_s = r.iteration_time_s;
    u.variables_relinearized = free;
    u.factors_linearized = problem_.num_factors();
    IterationRecord rec = r;
    rec.iteration = u.update;
    summary_.total_time_s += r.iteration_time_s;
    rec.cumulative_time_s = summary_.total_time_s;
    summary_.iterations = u.update;
    summary_.accepted_steps += r.accepted ? 1 : 0;
    summary_.linear_solves += 1;
    summary_.final_cost = r.cost;
    summary_.records.push_back(rec);
    updates_.push_back(u);
    if (progress) progress(u);
    return options.settings.callback ? options.settings.callback(r) : true;
  };
  Summary batch = SolveDogLeg(o, &problem_);
  // Everything may have moved: S per factor at the estimate, and a full
  // relinearization before the next step.
  const int m = problem_.num_factors();
  ParallelFor(m, options_.num_threads, [&](int begin, int end, int) {
    for (int f = begin; f < end; ++f) st.factor_objective[f] = problem_.FactorObjective(f);
  });
  objective_ = 0.0;
  for (int f = 0; f < m; ++f) objective_ += st.factor_objective[f];
  std::fill(st.factor_valid.begin(), st.factor_valid.end(), 1);
  for (int v = 0; v < problem_.num_variables(); ++v) st.last_moved[v] = st.updates;
  st.stale = true;
  summary_.final_cost = 0.5 * objective_;
  summary_.linearize_time_s += batch.linearize_time_s;
  summary_.linear_solve_time_s += batch.linear_solve_time_s;
  summary_.evaluate_time_s += batch.evaluate_time_s;
  // Rounds of the same problem repeat the same structural warnings: once each.
  for (const std::string& w : batch.warnings) {
    const std::string warning = "final batch dog-leg: " + w;
    if (std::find(summary_.warnings.begin(), summary_.warnings.end(), warning) == summary_.warnings.end()) {
      summary_.warnings.push_back(warning);
    }
  }
  summary_.message = std::to_string(st.updates) + " updates; final batch dog-leg: " + batch.message;
  return batch;
}

namespace internal {

const SquareRootInformation& IncrementalInspector::factor() const {
  const Status s = solver_.state_->system->EnsureFactored(solver_.problem_, nullptr);
  RISE_CHECK(s.ok()) << s.message();
  return solver_.state_->system->factor();
}
const std::vector<int>& IncrementalInspector::last_local_roots() const { return solver_.state_->local_roots; }
const std::vector<int>& IncrementalInspector::last_local_points() const { return solver_.state_->local_points; }
const Eigen::VectorXd& IncrementalInspector::last_step_taken() const { return solver_.state_->proposal.h_taken; }
double IncrementalInspector::last_predicted_reduction() const { return solver_.state_->proposal.predicted; }
Eigen::VectorXd IncrementalInspector::last_step_origin() const {
  const IncrementalSolver::Proposal& p = solver_.state_->proposal;
  if (p.from_estimate) return p.origin;
  Eigen::VectorXd origin = solver_.state_->last_step;
  if (!p.local) return origin;
  for (size_t i = 0; i < p.local_columns.size(); ++i) origin[p.local_columns[i]] = p.local_origin[i];
  return origin;
}
const Eigen::VectorXd& IncrementalInspector::gradient() const { return solver_.state_->system->gradient(); }
const std::vector<double>& IncrementalInspector::linearization_point() const { return solver_.state_->x_lin; }
int IncrementalInspector::column(int variable) const { return solver_.state_->system->column(variable); }
Eigen::VectorXd IncrementalInspector::Damping() const { return solver_.state_->system->Damping(); }
const Eigen::VectorXd& IncrementalInspector::last_step() const { return solver_.state_->last_step; }
const Eigen::VectorXd& IncrementalInspector::last_scale() const { return solver_.state_->scale; }
double IncrementalInspector::last_radius() const { return solver_.state_->last_step_radius; }
const Eigen::VectorXd& IncrementalInspector::last_gauss_newton_step() const { return solver_.state_->proposal.h_gn; }
const Eigen::VectorXd& IncrementalInspector::last_back_substitution_tolerance() const {
  return solver_.state_->proposal.tolerance;
}
const Eigen::VectorXd& IncrementalInspector::delta() const { return solver_.state_->delta; }

}  // namespace internal

RefinementRounds RefineInRounds(IncrementalSolver* solver, const DogLegOptions& options, int round_iterations,
                                const std::function<int()>& prepare,
                                const std::function<void(const UpdateSummary&)>& progress) {
  RISE_CHECK(round_iterations > 0) << round_iterations;
  RefinementRounds out;
  DogLegOptions o = options;
  const int total = options.settings.stop.max_iterations;
  bool prepare_left = static_cast<bool>(prepare);
  while (out.iterations < total && !solver->failed()) {
    o.settings.stop.max_iterations = std::min(round_iterations, total - out.iterations);
    out.last = solver->RefineInBatch(o, progress);
    ++out.rounds;
    out.iterations += std::max(0, out.last.iterations);
    if (out.last.termination == TerminationType::kFailure) break;
    if (!out.last.records.empty()) {
      // The next round goes on from where this one's trust region ended, but
      // no further than 3 steps' length: after good steps Delta can be far
      // past them, and a round that starts with a poor step would halve it
      // for many rejected iterations before it bites (measured on
      // ladybug-73: ten rejections at one rho).
      const IterationRecord& r = out.last.records.back();
      double radius = UpdateTrustRadius(r.rho, r.step_norm, r.radius);
      if (r.step_norm > 0.0) radius = std::min(radius, 3.0 * r.step_norm);
      // A rejected Gauss-Newton step would come back unchanged from the same
      // linearization (ladybug-73 spent two whole rounds on one at rho -1.51).
      if (!r.accepted && r.step_kind == StepKind::kGaussNewton) radius = HalveBelowStep(radius, r.step_norm);
      o.initial_radius = std::max(std::min(radius, options.max_radius), options.min_radius);
    }
    const bool round_converged = out.last.termination == TerminationType::kConverged;
    if (!prepare_left) {
      out.converged = round_converged;
      break;
    }
    const int moved = prepare();
    if (round_converged && moved == 0) {
      out.converged = true;
      break;
    }
    if (out.last.iterations <= 0) break;  // nothing left to do (e.g. converged at the start).
    // Nothing left to rescue: the rest runs as one round, without restarts.
    if (moved == 0) prepare_left = false, round_iterations = total;
  }
  return out;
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
