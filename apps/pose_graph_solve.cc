// SPDX-License-Identifier: BSD-3-Clause
#include "pose_graph_solve.h"

#include <algorithm>
#include <memory>
#include <utility>

#include "rise/core/timer.h"
#include "rise/model/problem.h"
#include "rise/model/se3_factors.h"
#include "rise/online/feeds.h"
#include "rise/solve/batch_solvers.h"

namespace rise::app {
namespace {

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

Result<PoseGraphRun> SolveBatch(const PoseGraph& graph, const PoseGraphSolveOptions& options) {
  Problem problem;
  const PoseGraphIds ids = AddPoseGraphToProblem(graph, options.kernel, &problem);
  // One gauge per part of the graph (the first pose of each; pose 0's first).
  for (const std::vector<int>& part : PoseGraphComponents(graph)) problem.SetConstant(ids.poses[part.front()], true);
  PoseGraphRun run;
  run.method = options.method;
  run.initial_objective = problem.Objective(options.num_threads);

  auto configure = [&](BatchSettings* s) {
    if (options.max_iterations >= 0) s->stop.max_iterations = options.max_iterations;
    s->num_threads = options.num_threads;
    s->robustification = options.batch_robustification;
    s->callback = options.batch_callback;
    // A pose graph's reduced system is as sparse as the graph at every size:
    // CHOLMOD beats the dense path even at 100 poses (measured on a 10 x 10
    // sphere: 5 ms instead of 25 ms per dog-leg iteration).
    s->linear_solver.dense_threshold = options.dense_threshold;
  };
  Summary summary;
  const Timer timer;
  if (options.method == "dogleg") {
    DogLegOptions o = options.paper_preset ? DogLegOptions::PaperPreset() : DogLegOptions();
    configure(&o.settings);
    if (Status s = o.Validate(); !s.ok()) return s;
    summary = SolveDogLeg(o, &problem);
  } else if (options.method == "gn") {
    GaussNewtonOptions o = options.paper_preset ? GaussNewtonOptions::PaperPreset() : GaussNewtonOptions();
    configure(&o.settings);
    if (Status s = o.Validate(); !s.ok()) return s;
    summary = SolveGaussNewton(o, &problem);
  } else if (options.method == "lm") {
    LevenbergMarquardtOptions o =
        options.paper_preset ? LevenbergMarquardtOptions::PaperPreset() : LevenbergMarquardtOptions();
    configure(&o.settings);
    if (Status s = o.Validate(); !s.ok()) return s;
    summary = SolveLevenbergMarquardt(o, &problem);
  } else {
    return Status::InvalidArgument("unknown method '" + options.method + "': expected dogleg, gn, lm, rise or isam");
  }
  run.time_s = summary.total_time_s >= 0.0 ? summary.total_time_s : timer.ElapsedSeconds();
  FillTermination(summary, &run);
  run.objective = problem.Objective(options.num_threads);
  run.estimate = PosesOf(problem, ids.poses);
  return run;
}

// RISE or iSAM through SolvePoseGraphOnline: one pose per update, pose 0
// constant, new poses predicted from the estimate with the odometry edge.
Result<PoseGraphRun> SolveIncremental(const PoseGraph& graph, const PoseGraphSolveOptions& options) {
  OnlineRunOptions online;
  IncrementalOptions& o = online.incremental;
  o.method = options.method == "rise" ? IncrementalMethod::kRise : IncrementalMethod::kIsam;
  o.initial_radius = options.initial_radius;
  o.relinearize_every = options.relinearize_every;
  o.reorder_work_ratio = options.reorder_work_ratio;
  o.relinearize_model_error = options.relinearize_model_error;
  o.robustification = options.incremental_robustification;
  o.num_threads = options.num_threads;
  if (Status s = o.Validate(); !s.ok()) return s;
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
  run.method = options.method;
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
  return run;
}

}  // namespace

bool IsIncrementalMethod(const std::string& method) { return method == "rise" || method == "isam"; }

Result<PoseGraphRun> SolvePoseGraph(const PoseGraph& graph, const PoseGraphSolveOptions& options) {
  if (Status s = options.kernel.Validate(); !s.ok()) return s;
  if (graph.num_poses() == 0) return Status::InvalidArgument("the pose graph has no poses");
  if (IsIncrementalMethod(options.method)) {
    Result<PoseGraphRun> run = SolveIncremental(graph, options);
    if (run.ok()) {
      // The same initial objective as the batch methods report: S of the
      // whole graph at graph.poses.
      Problem problem;
      AddPoseGraphToProblem(graph, options.kernel, &problem);
      run->initial_objective = problem.Objective(options.num_threads);
      // The engine's own initial cost is that of its first update (pose 0
      // alone: 0); a report's initial_cost is the graph's, as for batch.
      run->summary.initial_cost = 0.5 * run->initial_objective;
    }
    return run;
  }
  return SolveBatch(graph, options);
}

Result<PoseParametrization> ParsePoseParametrization(const std::string& name) {
  if (name == "se3") return PoseParametrization::kSe3;
  if (name == "euler") return PoseParametrization::kEuler;
  return Status::InvalidArgument("unknown parametrization '" + name + "': expected se3 or euler");
}

const char* PoseParametrizationName(PoseParametrization p) {
  return p == PoseParametrization::kSe3 ? "se3" : "euler";
}

Result<Robustification> ParseRobustification(const std::string& name) {
  if (name == "sqrt-cost") return Robustification::kSqrtCost;
  if (name == "irls") return Robustification::kIrls;
  return Status::InvalidArgument("unknown robustification '" + name + "': expected sqrt-cost or irls");
}

const char* RobustificationName(Robustification how) {
  return how == Robustification::kSqrtCost ? "sqrt-cost" : "irls";
}

}  // namespace rise::app
