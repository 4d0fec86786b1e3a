// SPDX-License-Identifier: BSD-3-Clause
#include "pose_graph_solve.h"

#include <algorithm>
#include <memory>
#include <utility>

#include "rise/core/se3.h"
#include "rise/core/timer.h"
#include "rise/model/problem.h"
#include "rise/model/se3_factors.h"
#include "rise/solve/batch_solvers.h"

namespace rise::app {
namespace {

Vector6d ToVector(const double* p) { return Eigen::Map<const Vector6d>(p); }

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
  problem.SetConstant(ids.poses[0], true);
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

Result<PoseGraphRun> SolveIncremental(const PoseGraph& graph, const PoseGraphSolveOptions& options) {
  IncrementalOptions o;
  o.method = options.method == "rise" ? IncrementalMethod::kRise : IncrementalMethod::kIsam;
  o.initial_radius = options.initial_radius;
  o.relinearize_every = options.relinearize_every;
  o.robustification = options.incremental_robustification;
  o.num_threads = options.num_threads;
  if (Status s = o.Validate(); !s.ok()) return s;

  const int n = graph.num_poses();
  // Edges by their larger endpoint, in file order: update k adds pose k and
  // every edge that closes on it.
  std::vector<std::vector<int>> ending_at(n);
  for (int e = 0; e < graph.num_edges(); ++e) {
    const PoseGraph::Edge& edge = graph.edges[e];
    ending_at[std::max(edge.i, edge.j)].push_back(e);
  }

  IncrementalSolver solver(o);
  PoseGraphRun run;
  run.method = options.method;
  std::vector<int> ids(n, -1);
  const Timer timer;
  for (int k = 0; k < n; ++k) {
    Vector6d init = Eigen::Map<const Vector6d>(graph.poses[k].data());
    if (options.init == IncrementalInit::kPredict && k > 0 && !ending_at[k].empty()) {
      const PoseGraph::Edge& edge = graph.edges[ending_at[k].front()];
      const Vector6d measured = Eigen::Map<const Vector6d>(edge.measurement.data());
      const int other = std::min(edge.i, edge.j);
      const Vector6d at = ToVector(solver.problem().values(ids[other]));
      init = Se3Compose(at, edge.i == other ? measured : Se3Inverse(measured));
    }
    ids[k] = solver.AddVariable(Manifold::kSe3, VariableRole::kPose, init.data(), 6);
    if (k == 0) solver.SetConstant(ids[0], true);
    for (int e : ending_at[k]) {
      const PoseGraph::Edge& edge = graph.edges[e];
      solver.AddFactor(
          std::make_unique<Se3BetweenFactor>(
              ids[edge.i], ids[edge.j], Eigen::Map<const Vector6d>(edge.measurement.data()), edge.sqrt_information),
          options.kernel);
    }
    const UpdateSummary u = solver.Update();
    if (options.update_callback) options.update_callback(u);
    if (u.failed || solver.failed()) break;
  }
  run.time_s = timer.ElapsedSeconds();
  FillTermination(solver.summary(), &run);
  run.iterations = static_cast<int>(solver.updates().size());
  run.failed = solver.failed();
  run.interrupted = false;
  run.objective = solver.objective();
  if (options.final_relinearize && !run.failed) {
    const UpdateSummary u = solver.Relinearize();
    if (!u.failed) run.objective_relinearized = solver.objective();
  }
  // Poses an early termination never reached keep their initial values.
  run.estimate = graph.poses;
  for (int k = 0; k < n; ++k) {
    if (ids[k] >= 0) std::copy_n(solver.problem().values(ids[k]), 6, run.estimate[k].data());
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
    }
    return run;
  }
  return SolveBatch(graph, options);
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
