// SPDX-License-Identifier: BSD-3-Clause
// Solve() for BAL problems and pose graphs: the batch methods on one Problem,
// or the online feeds (feeds.cc) for RISE and iSAM.
#include "rise/online/solve.h"

#include <algorithm>
#include <string>
#include <utility>

#include "rise/core/timer.h"
#include "rise/model/problem.h"
#include "rise/model/se3_factors.h"

namespace rise {
namespace {

// BAL, camera by camera; the reported costs cover every observation.
Summary SolveBalIncrementally(const BalSolveOptions& options, BalProblem* bal) {
  OnlineRunOptions o = options.online;
  o.incremental.method = IncrementalMethodOf(options.solve.method);
  o.incremental.num_threads = options.solve.num_threads;
  o.kernel = options.kernel;
  o.constant_cameras = options.constant_cameras;
  // initial_cost over every observation at the input, as the batch solvers
  // report it (the online summary's own starts with the first pair only).
  Problem input;
  AddBalToProblem(*bal, options.kernel, &input);
  const double initial_cost = input.Cost(options.solve.num_threads);
  const OnlineRun run = SolveBalOnline(*bal, o, bal);
  Summary summary = run.summary;
  summary.initial_cost = initial_cost;
  // final_cost over every observation too: ones whose camera or point never
  // entered (no second view) count at their input values, as in batch.
  Problem output;
  AddBalToProblem(*bal, options.kernel, &output);
  summary.final_cost = output.Cost(options.solve.num_threads);
  if (run.factors < bal->num_observations()) {
    summary.warnings.push_back(std::to_string(bal->num_observations() - run.factors) + " of " +
                               std::to_string(bal->num_observations()) +
                               " observations never entered (their camera or point was not seen twice): "
                               "kept at the input");
  }
  return summary;
}

std::vector<std::array<double, 6>> PosesOf(const Problem& problem, const std::vector<int>& ids) {
  std::vector<std::array<double, 6>> poses(ids.size());
  for (size_t k = 0; k < ids.size(); ++k) std::copy_n(problem.values(ids[k]), 6, poses[k].data());
  return poses;
}

void FillTermination(const Summary& summary, PoseGraphRun* run) {
  run->summary = summary;
  run->iterations = summary.iterations;
  run->interrupted = summary.termination == TerminationType::kNoConvergence;
  run->failed = summary.termination == TerminationType::kFailure;
  run->termination = TerminationTypeName(summary.termination);
  run->message = summary.message;
}

Result<PoseGraphRun> SolvePoseGraphBatch(const PoseGraphSolveOptions& options, const PoseGraph& graph) {
  if (Status s = options.solve.Validate(); !s.ok()) return s;
  Problem problem;
  const PoseGraphIds ids = AddPoseGraphToProblem(graph, options.kernel, &problem);
  // One gauge per part of the graph (the first pose of each; pose 0's first).
  for (const std::vector<int>& part : PoseGraphComponents(graph)) problem.SetConstant(ids.poses[part.front()], true);
  PoseGraphRun run;
  run.method = options.solve.method;
  run.initial_objective = problem.Objective(options.solve.num_threads);
  const Timer timer;
  const Summary summary = Solve(options.solve, &problem);
  run.time_s = summary.total_time_s >= 0.0 ? summary.total_time_s : timer.ElapsedSeconds();
  FillTermination(summary, &run);
  run.objective = problem.Objective(options.solve.num_threads);
  run.estimate = PosesOf(problem, ids.poses);
  return run;
}

// RISE or iSAM through SolvePoseGraphOnline: one pose per update, pose 0
// constant, new poses predicted from the estimate with the odometry edge.
Result<PoseGraphRun> SolvePoseGraphIncrementally(const PoseGraphSolveOptions& options, const PoseGraph& graph) {
  OnlineRunOptions online = OnlineRunOptions::PoseGraph();
  online.incremental = options.incremental;
  online.incremental.method = IncrementalMethodOf(options.solve.method);
  online.incremental.num_threads = options.solve.num_threads;
  if (Status s = online.incremental.Validate(); !s.ok()) return s;
  online.kernel = options.kernel;
  online.pose_parametrization = options.pose_parametrization;
  online.final_relinearizations = options.final_relinearize ? 1 : 0;
  online.final_tolerance = 0.0;
  if (options.update_callback) {
    online.progress = [&](const FeedStep& step) {
      if (step.item >= 0) options.update_callback(step.update);
    };
  }

  PoseGraphRun run;
  run.method = options.solve.method;
  const Timer timer;
  const OnlineRun online_run = SolvePoseGraphOnline(graph, online, &run.estimate);
  const double wall_s = timer.ElapsedSeconds();
  // Split the steps: one per pose, then (optionally) the extra relinearization,
  // which neither the reported objective nor time_s includes.
  double extra_s = 0.0;
  int updates = 0;
  const UpdateSummary* last_item = nullptr;
  const UpdateSummary* extra = nullptr;
  for (const FeedStep& step : online_run.steps) {
    if (step.item >= 0) {
      last_item = &step.update;
      run.updates.push_back(step.update);
      ++updates;
    } else {
      extra = &step.update;
      extra_s += step.update.time_s;
    }
  }
  FillTermination(online_run.summary, &run);
  run.iterations = updates;
  run.interrupted = false;
  run.failed = online_run.failed;
  run.time_s = wall_s - extra_s;
  if (extra == nullptr || run.failed) {
    run.objective = online_run.objective;
  } else {
    run.objective = last_item->objective;
    run.objective_relinearized = online_run.objective;
  }
  // The same initial objective as the batch methods report: S of the whole
  // graph at graph.poses. The engine's own initial cost is that of its first
  // update (pose 0 alone: 0); a report's initial_cost is the graph's.
  Problem problem;
  AddPoseGraphToProblem(graph, options.kernel, &problem);
  run.initial_objective = problem.Objective(options.solve.num_threads);
  run.summary.initial_cost = 0.5 * run.initial_objective;
  return run;
}

}  // namespace

Summary Solve(const BalSolveOptions& options, BalProblem* bal) {
  for (int c : options.constant_cameras) {
    if (c < 0 || c >= bal->num_cameras()) {
      Summary summary;
      summary.method = MethodName(options.solve.method);
      summary.message = "invalid options: BalSolveOptions::constant_cameras: camera " + std::to_string(c) +
                        ", but the problem has " + std::to_string(bal->num_cameras()) + " cameras";
      return summary;
    }
  }
  if (IsIncremental(options.solve.method)) return SolveBalIncrementally(options, bal);
  Problem problem;
  const BalProblemIds ids = AddBalToProblem(*bal, options.kernel, &problem);
  for (int c : options.constant_cameras) problem.SetConstant(ids.cameras[c], true);
  const Summary summary = Solve(options.solve, &problem);
  CopyEstimateToBal(problem, ids, bal);  // on kFailure, the input as it was.
  return summary;
}

SolveOptions PoseGraphSolveOptions::BatchDefaults() {
  SolveOptions o;
  o.paper_preset = true;
  // CHOLMOD beats the dense path even at 100 poses (measured on a 10 x 10
  // sphere: 5 ms instead of 25 ms per dog-leg iteration).
  o.linear_solver.dense_threshold = 0;
  return o;
}

Result<PoseGraphRun> Solve(const PoseGraphSolveOptions& options, const PoseGraph& graph) {
  if (Status s = options.kernel.Validate(); !s.ok()) return s;
  if (graph.num_poses() == 0) return Status::InvalidArgument("the pose graph has no poses");
  if (IsCeres(options.solve.method)) {
    return Status::InvalidArgument(std::string("method ") + MethodName(options.solve.method) +
                                   ": pose graphs are solved by dogleg, gn, lm, rise or isam");
  }
  if (IsIncremental(options.solve.method)) return SolvePoseGraphIncrementally(options, graph);
  return SolvePoseGraphBatch(options, graph);
}

}  // namespace rise
