// SPDX-License-Identifier: BSD-3-Clause
// The online run's options and what every feed shares: a recorded step per
// item and the final relinearizations. The feeds themselves are in
// posegraph_feed.cc and bal_feed.cc.
#include "rise/online/feeds.h"

#include <cmath>
#include <cstdio>
#include <limits>
#include <string>

#include "feed_run.h"
#include "rise/core/timer.h"
#include "rise/solve/batch_solvers.h"

namespace rise {
namespace internal {
namespace {

// The final relinearizations. `prepared`: the prepare step already run for
// them (e.g. before leftovers were staged); otherwise it runs here.
void FinishRun(IncrementalSolver* solver, const OnlineRunOptions& options, OnlineRun* run, const PrepareStep& prepare,
               const Prepared* prepared) {
  // Nothing entered and nothing staged (e.g. no observations): nothing to
  // polish. Leftovers staged for the batch rounds still count.
  const bool staged = solver->problem().num_factors() > 0 &&
                      options.final_refinement == FinalRefinement::kBatchDogLeg && options.final_relinearizations > 0;
  if (run->steps.empty() && !staged) {
    run->summary = solver->summary();
    run->objective = solver->objective();
    return;
  }
  if (options.final_refinement == FinalRefinement::kBatchDogLeg) {
    run->summary = solver->summary();
    if (options.final_relinearizations > 0 && !solver->failed()) {
      Prepared pending = prepared != nullptr ? *prepared : RunPrepare(prepare);
      DogLegOptions d;
      d.settings.num_threads = options.incremental.num_threads;
      d.settings.stop.max_iterations = options.final_relinearizations;
      d.settings.stop.function_tolerance = options.final_tolerance;
      if (options.final_regularization >= 0.0) d.settings.regularization = options.final_regularization;
      const RefinementRounds rounds = RefineInRounds(
          solver, d, options.final_round_iterations,
          prepare ? std::function<int()>([&] {
            pending = RunPrepare(prepare);
            return pending.moved;
          })
                  : std::function<int()>(),
          [&](const UpdateSummary& u) {
            FeedStep step;
            step.step = static_cast<int>(run->steps.size()) + 1;
            step.item = -1;
            step.retriangulated = pending.moved;
            step.retriangulation_visited = pending.visited;
            step.retriangulate_time_s = pending.time_s;
            pending = Prepared();
            step.update = u;
            step.new_variables = u.new_variables;
            step.new_factors = u.new_factors;
            run->steps.push_back(step);
            if (options.progress) options.progress(step);
          });
      if (pending.time_s > 0.0 && !run->steps.empty()) {
        // The pass after the last round, which found nothing left to move.
        run->steps.back().retriangulation_visited += pending.visited;
        run->steps.back().retriangulate_time_s += pending.time_s;
      }
      run->summary = solver->summary();
      if (rounds.converged) {
        run->summary.termination = TerminationType::kConverged;
        run->summary.message += " (converged after " + std::to_string(rounds.rounds) + " rounds)";
      } else if (rounds.last.termination == TerminationType::kFailure) {
        run->summary.warnings.push_back("final batch dog-leg failed (" + rounds.last.message +
                                        "); the online estimate is kept");
      }
    }
    run->failed = solver->failed();
    run->objective = solver->objective();
    return;
  }
  if (options.final_regularization >= 0.0) solver->set_regularization(options.final_regularization);
  const bool converged =
      RelinearizeUntilConverged(solver, options.final_relinearizations, options.final_tolerance, [&] {
        return RecordStep(solver, -1, options, run, true, RunPrepare(prepare)).update;
      });
  run->summary = solver->summary();
  if (converged) {
    run->summary.termination = TerminationType::kConverged;
    run->summary.message += "; final relinearizations converged (relative decrease < " +
                            std::to_string(options.final_tolerance) + ")";
  }
  run->failed = solver->failed();
  run->objective = solver->objective();
}

}  // namespace

// A run that did nothing because the options are invalid: failed, saying why.
bool InvalidOptions(const OnlineRunOptions& options, OnlineRun* run) {
  const Status s = options.Validate();
  if (s.ok()) return false;
  run->failed = true;
  run->summary.termination = TerminationType::kFailure;
  run->summary.message = "invalid options: " + s.message();
  run->objective = std::numeric_limits<double>::quiet_NaN();
  return true;
}

Prepared RunPrepare(const PrepareStep& prepare) {
  if (!prepare) return Prepared();
  Timer timer;
  Prepared out = prepare();
  out.time_s = timer.ElapsedSeconds();
  return out;
}

FeedStep RecordStep(IncrementalSolver* solver, int item, const OnlineRunOptions& options, OnlineRun* run,
                    bool relinearize, const Prepared& prepared) {
  FeedStep step;
  step.retriangulated = prepared.moved;
  step.retriangulation_visited = prepared.visited;
  step.retriangulate_time_s = prepared.time_s;
  step.register_time_s = prepared.register_time_s;
  step.step = static_cast<int>(run->steps.size()) + 1;
  step.item = item;
  step.update = relinearize ? solver->Relinearize() : solver->Update();
  step.new_variables = step.update.new_variables;
  step.new_factors = step.update.new_factors;
  run->steps.push_back(step);
  if (options.progress) options.progress(step);
  return step;
}

void Finish(IncrementalSolver* solver, const OnlineRunOptions& options, OnlineRun* run, const PrepareStep& prepare,
            const Prepared* prepared) {
  FinishRun(solver, options, run, prepare, prepared);
  // An online run has no convergence test of its own, so it ends in
  // no_convergence, also when it fits the data exactly (a graph solved to
  // 1e-29). An exact fit is a test that holds: at most 1e-16 per residual row
  // (whitened residuals of 1e-8), the floor of the model test as well.
  if (run->failed || run->summary.termination != TerminationType::kNoConvergence) return;
  long long rows = 0;
  const Problem& problem = solver->problem();
  for (int f = 0; f < problem.num_factors(); ++f) rows += problem.factor(f).residual_dim();
  if (rows > 0 && run->objective <= 1e-16 * static_cast<double>(rows)) {
    run->summary.termination = TerminationType::kConverged;
    char buf[96];
    std::snprintf(buf, sizeof(buf), "; converged: exact fit (S = %.3g over %lld residual rows)", run->objective, rows);
    run->summary.message += buf;
  }
}

}  // namespace internal

Status OnlineRunOptions::Validate() const {
  if (Status s = incremental.Validate(); !s.ok()) return s;
  if (Status s = kernel.Validate(); !s.ok()) return s;
  const auto bad = [](const std::string& field, double value, const char* expected) {
    return Status::InvalidArgument("OnlineRunOptions::" + field + " = " + std::to_string(value) + ": " + expected);
  };
  if (final_relinearizations < 0) return bad("final_relinearizations", final_relinearizations, "must be >= 0");
  if (!(final_tolerance >= 0.0) || !std::isfinite(final_tolerance)) {
    return bad("final_tolerance", final_tolerance, "must be finite and >= 0");
  }
  if (final_round_iterations < 1) return bad("final_round_iterations", final_round_iterations, "must be >= 1");
  // < 0 keeps incremental.regularization; otherwise the same range it has.
  if (!std::isfinite(final_regularization) || final_regularization >= 1.0) {
    return bad("final_regularization", final_regularization, "must be < 1 (negative: keep incremental.regularization)");
  }
  if (!(retriangulate_min_gain >= 0.0) || !std::isfinite(retriangulate_min_gain)) {
    return bad("retriangulate_min_gain", retriangulate_min_gain, "must be finite and >= 0");
  }
  if (!(retriangulate_min_objective >= 0.0) || !std::isfinite(retriangulate_min_objective)) {
    return bad("retriangulate_min_objective", retriangulate_min_objective, "must be finite and >= 0");
  }
  return Status::Ok();
}

OnlineRunOptions OnlineRunOptions::PoseGraph() {
  OnlineRunOptions o;
  o.incremental = IncrementalOptions::PoseGraph();
  o.kernel = RobustKernel();
  o.final_relinearizations = 0;
  o.final_refinement = FinalRefinement::kRelinearizations;
  o.final_regularization = -1.0;
  o.retriangulate = false;
  o.retriangulate_min_gain = 0.0;
  o.retriangulate_min_objective = 0.0;
  o.register_cameras = false;
  return o;
}

}  // namespace rise
