// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_APPS_POSE_GRAPH_SOLVE_H_
#define RISE_APPS_POSE_GRAPH_SOLVE_H_

#include <array>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include "rise/core/status.h"
#include "rise/io/pose_graph.h"
#include "rise/model/robust_kernel.h"
#include "rise/online/feeds.h"
#include "rise/solve/incremental.h"
#include "rise/solve/summary.h"

namespace rise::app {

// One pose-graph solve as `rise spheres` and `rise posegraph` run it: pose 0
// held constant (the 6-DoF gauge; in a graph of several parts, each part's
// first pose), every edge a Se3BetweenFactor with `kernel`.
struct PoseGraphSolveOptions {
  std::string method = "dogleg";  // dogleg | gn | lm | rise | isam
  RobustKernel kernel;
  // Batch: the paper's Sec. VI settings (Delta_0 = 1, eps1 = eps2 = eps3 =
  // 0.01 with eps2 absolute, k_max = 500, lambda_0 = 1e-6, factor 10, no
  // Jacobian scaling) or the BA-style defaults of rise/solve/batch_solvers.h.
  bool paper_preset = true;
  int max_iterations = -1;  // -1: the preset's k_max.
  Robustification batch_robustification = Robustification::kIrls;
  // Incremental (RISE / iSAM): SolvePoseGraphOnline (rise/online/feeds.h),
  // one pose per Update in id order with the edges whose larger endpoint is
  // that pose; a new pose starts at the current estimate of its predecessor
  // composed with the odometry (iSAM 1.6's Pose3d_Pose3d_Factor::initialize).
  int relinearize_every = 100;
  double reorder_work_ratio = IncrementalOptions().reorder_work_ratio;
  double relinearize_model_error = IncrementalOptions().relinearize_model_error;
  double initial_radius = 1.0;  // Delta_0 for RISE.
  Robustification incremental_robustification = Robustification::kSqrtCost;
  // Incremental only (batch methods are always SE(3)): kEuler is iSAM 1.6's
  // (x, y, z, yaw, pitch, roll) with additive updates (EulerPose3BetweenFactor).
  PoseParametrization pose_parametrization = PoseParametrization::kSe3;
  bool final_relinearize = false;  // also report S after one extra Relinearize() at the end.
  int num_threads = 1;
  int dense_threshold = 0;           // batch: LinearSolverOptions::dense_threshold (0: always CHOLMOD).
  IterationCallback batch_callback;  // per batch iteration; may be empty.
  std::function<void(const UpdateSummary&)> update_callback;  // per incremental update; may be empty.
};

// What one solve gave, in the paper's units (objective S = sum of C, no 1/2).
struct PoseGraphRun {
  std::string method;
  double initial_objective = std::numeric_limits<double>::quiet_NaN();  // S at graph.poses.
  double objective = std::numeric_limits<double>::quiet_NaN();          // S at the final estimate.
  // Incremental with final_relinearize: S after the extra Relinearize(); NaN otherwise.
  double objective_relinearized = std::numeric_limits<double>::quiet_NaN();
  double time_s = 0.0;       // wall time of the solve (incremental: all updates, not the extra relinearization).
  int iterations = 0;        // batch: Summary::iterations; incremental: updates run.
  bool interrupted = false;  // batch hit k_max (TerminationType::kNoConvergence).
  bool failed = false;       // batch kFailure, or IncrementalSolver::failed() (iSAM's early termination).
  std::string termination;   // converged | no_convergence | failure
  std::string message;
  Summary summary;                              // the solver's own summary.
  std::vector<std::array<double, 6>> estimate;  // final poses (w, t).
  std::vector<UpdateSummary> updates;           // incremental: one per pose, in order.
};

bool IsIncrementalMethod(const std::string& method);

// Runs one method on `graph` (graph.poses is the initial estimate). Unknown
// method or invalid options: InvalidArgument; numerical trouble is reported
// in the run (failed), never as an error.
Result<PoseGraphRun> SolvePoseGraph(const PoseGraph& graph, const PoseGraphSolveOptions& options);

// "se3" / "euler" and back.
Result<PoseParametrization> ParsePoseParametrization(const std::string& name);
const char* PoseParametrizationName(PoseParametrization p);

// "sqrt-cost" / "irls" and back.
Result<Robustification> ParseRobustification(const std::string& name);
const char* RobustificationName(Robustification how);

}  // namespace rise::app

#endif  // RISE_APPS_POSE_GRAPH_SOLVE_H_
