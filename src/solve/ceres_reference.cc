// SPDX-License-Identifier: BSD-3-Clause
#include "rise/solve/ceres_reference.h"

#include <algorithm>
#include <memory>
#include <vector>

#include <ceres/ceres.h>
#include <glog/logging.h>

#include "rise/core/so3.h"
#include "rise/core/timer.h"

#include "ceres_problem.h"

namespace rise {
namespace {

using internal::BuildCeresProblem;


class Recorder final : public ceres::IterationCallback {
 public:
  Recorder(Summary* summary, const rise::IterationCallback& user) : summary_(summary), user_(user) {}
  ceres::CallbackReturnType operator()(const ceres::IterationSummary& it) override {
    if (it.iteration == 0) return ceres::SOLVER_CONTINUE;  // Ceres's row 0 is the initial state.
    IterationRecord r;
    r.iteration = it.iteration;
    r.cost = it.cost;
    r.cost_change = it.step_is_successful ? it.cost_change : 0.0;
    r.gradient_max_norm = it.gradient_max_norm;
    r.step_norm = it.step_norm;
    r.radius = it.trust_region_radius;
    r.rho = it.relative_decrease;
    r.accepted = it.step_is_successful;
    r.step_kind = StepKind::kNone;
    r.iteration_time_s = it.iteration_time_in_seconds;
    r.cumulative_time_s = it.cumulative_time_in_seconds;
    summary_->records.push_back(r);
    if (user_ && !user_(r)) {
      stopped_ = true;
      return ceres::SOLVER_TERMINATE_SUCCESSFULLY;
    }
    return ceres::SOLVER_CONTINUE;
  }
  bool stopped() const { return stopped_; }

 private:
  bool stopped_ = false;
  Summary* summary_;
  const rise::IterationCallback& user_;
};

}  // namespace

Summary SolveWithCeres(const CeresReferenceOptions& options, Problem* problem) {
  Summary summary;
  summary.method = options.method == CeresReferenceOptions::Method::kDogLeg ? "ceres-dogleg" : "ceres-lm";
  summary.num_threads = options.num_threads;
  if (Status s = options.stop.Validate(); !s.ok()) {
    summary.message = "invalid options: " + s.message();
    return summary;
  }
  Timer timer;
  // Work on a copy of the parameters: on failure the problem keeps its estimate.
  std::vector<double> params = problem->parameters();
  ceres::Problem::Options problem_options;
  problem_options.manifold_ownership = ceres::TAKE_OWNERSHIP;
  ceres::Problem ceres_problem(problem_options);
  auto block = [&](int v) { return params.data() + problem->parameter_offset(v); };
  BuildCeresProblem(*problem, &params, &ceres_problem);

  ceres::Solver::Options so;
  so.linear_solver_type = ceres::SPARSE_SCHUR;
  so.sparse_linear_algebra_library_type = ceres::SUITE_SPARSE;
  auto* ordering = new ceres::ParameterBlockOrdering;
  for (int v = 0; v < problem->num_variables(); ++v) {
    if (problem->factors_of(v).empty()) continue;
    ordering->AddElementToGroup(block(v), problem->role(v) == VariableRole::kPoint ? 0 : 1);
  }
  so.linear_solver_ordering.reset(ordering);
  so.trust_region_strategy_type =
      options.method == CeresReferenceOptions::Method::kDogLeg ? ceres::DOGLEG : ceres::LEVENBERG_MARQUARDT;
  so.dogleg_type = ceres::TRADITIONAL_DOGLEG;
  so.max_num_iterations = options.stop.max_iterations;
  so.function_tolerance = options.stop.function_tolerance;
  so.gradient_tolerance = options.stop.gradient_tolerance;
  so.parameter_tolerance = options.stop.parameter_tolerance;
  so.num_threads = options.num_threads;
  so.logging_type = ceres::SILENT;
  so.minimizer_progress_to_stdout = false;
  Recorder recorder(&summary, options.callback);
  so.callbacks.push_back(&recorder);
  so.update_state_every_iteration = false;

  ceres::Solver::Summary cs;
  // Ceres logs every rejected LM factorization as a glog warning on stderr;
  // rise reports through the Summary instead, so keep glog quiet meanwhile.
  const int saved_minloglevel = FLAGS_minloglevel;
  FLAGS_minloglevel = std::max(saved_minloglevel, 2);
  ceres::Solve(so, &ceres_problem, &cs);
  FLAGS_minloglevel = saved_minloglevel;
  summary.total_time_s = timer.ElapsedSeconds();
  summary.initial_cost = cs.initial_cost;
  summary.final_cost = cs.final_cost;
  summary.iterations = static_cast<int>(summary.records.size());
  // Ceres counts its iteration 0 (the initial point) as a successful step.
  summary.accepted_steps = 0;
  for (const IterationRecord& r : summary.records) summary.accepted_steps += r.accepted;
  summary.linear_solves = cs.num_linear_solves;
  summary.linearize_time_s = cs.jacobian_evaluation_time_in_seconds;
  summary.linear_solve_time_s = cs.linear_solver_time_in_seconds;
  summary.evaluate_time_s = cs.residual_evaluation_time_in_seconds;
  summary.message = cs.message;
  switch (cs.termination_type) {
    case ceres::CONVERGENCE:
    case ceres::USER_SUCCESS:
      summary.termination = TerminationType::kConverged;
      break;
    case ceres::NO_CONVERGENCE:
      summary.termination = TerminationType::kNoConvergence;
      break;
    default:
      summary.termination = TerminationType::kFailure;
      break;
  }
  if (recorder.stopped()) {
    summary.termination = TerminationType::kNoConvergence;
    summary.message = "stopped by callback";
  }
  if (summary.IsSolutionUsable()) problem->set_parameters(params);
  return summary;
}

}  // namespace rise
