// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_ONLINE_SOLVE_H_
#define RISE_ONLINE_SOLVE_H_

#include <array>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include "rise/core/status.h"
#include "rise/io/bal.h"
#include "rise/io/pose_graph.h"
#include "rise/model/robust_kernel.h"
#include "rise/online/feeds.h"
#include "rise/solve/incremental.h"
#include "rise/solve/method.h"
#include "rise/solve/summary.h"

namespace rise {

// Solve() for the problems rise reads, with any Method: a batch method on
// the whole problem, or RISE / iSAM fed a camera or a pose per update.

// Bundle adjustment of a BAL problem.
struct BalSolveOptions {
  SolveOptions solve;  // the method and the batch methods' settings.
  RobustKernel kernel{LossType::kPseudoHuber, 1.0, KernelMode::kPerBlock};  // every observation's (pixels).
  std::vector<int> constant_cameras;  // BAL camera indices held constant (a gauge).
  // RISE / iSAM: SolveBalOnline's settings (the online BA defaults); its
  // method, kernel, num_threads and constant_cameras are taken from the above.
  OnlineRunOptions online;
};

// Refines `bal`'s cameras and points in place. Incremental methods run camera
// by camera (SolveBalOnline); their initial and final cost are over every
// observation, as batch reports them, and a warning counts the observations
// that never entered. Use the estimate only if summary.IsSolutionUsable().
Summary Solve(const BalSolveOptions& options, BalProblem* bal);

// A pose graph: pose 0 held constant (the 6-DoF gauge; in a graph of several
// parts, each part's first pose), every edge a Se3BetweenFactor with `kernel`.
struct PoseGraphSolveOptions {
  // The method (any but Ceres's) and the batch methods' settings; by default
  // the paper's preset, as `rise spheres` runs it, and CHOLMOD at every size.
  SolveOptions solve = BatchDefaults();
  RobustKernel kernel;
  // RISE / iSAM (SolvePoseGraphOnline: one pose per update in id order, a new
  // pose predicted from its predecessor and the odometry); method and
  // num_threads are solve's.
  IncrementalOptions incremental = IncrementalOptions::PoseGraph();
  // Incremental only (batch methods are always SE(3)): kEuler is iSAM 1.6's
  // (x, y, z, yaw, pitch, roll) with additive updates (EulerPose3BetweenFactor).
  PoseParametrization pose_parametrization = PoseParametrization::kSe3;
  bool final_relinearize = false;  // also report S after one extra Relinearize() at the end.
  std::function<void(const UpdateSummary&)> update_callback;  // per incremental update; may be empty.
  // The paper's Sec. VI batch settings with dense_threshold 0: a pose graph's
  // reduced system is as sparse as the graph at every size.
  static SolveOptions BatchDefaults();
};

// What one pose-graph solve gave, in the paper's units (objective S = sum of C, no 1/2).
struct PoseGraphRun {
  Method method = Method::kDogLeg;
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

// Runs options.solve.method on `graph` (graph.poses is the initial estimate).
// A Ceres method, an empty graph or invalid options: InvalidArgument;
// numerical trouble is reported in the run (failed), never as an error.
Result<PoseGraphRun> Solve(const PoseGraphSolveOptions& options, const PoseGraph& graph);

}  // namespace rise

#endif  // RISE_ONLINE_SOLVE_H_
