// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_ONLINE_FEEDS_H_
#define RISE_ONLINE_FEEDS_H_

#include <functional>
#include <vector>

#include "rise/io/bal.h"
#include "rise/io/pose_graph.h"
#include "rise/solve/incremental.h"

namespace rise {

// One time step of an online run: what arrived and what the update did.
struct FeedStep {
  int step = 0;             // 1-based.
  int item = -1;            // pose id, or BAL camera index (-1: the final relinearization).
  int new_variables = 0;
  int new_factors = 0;
  int retriangulated = 0;  // points moved to a better triangulation just before this step,
  double retriangulate_time_s = 0.0;  // in this long (not part of update.time_s).
  UpdateSummary update;
};
using FeedCallback = std::function<void(const FeedStep&)>;

// How SolvePoseGraphOnline parametrizes poses.
enum class PoseParametrization {
  kSe3,    // Manifold::kSe3 (w, t), Se3BetweenFactor: rise's own.
  kEuler,  // iSAM 1.6's: Manifold::kEuclidean (x, y, z, yaw, pitch, roll),
           // EulerPose3BetweenFactor (rise/model/euler_pose_factors.h). Gimbal lock included.
};

struct OnlineRunOptions {
  IncrementalOptions incremental;
  RobustKernel kernel;
  // After the last item, up to this many updates that relinearize
  // everything (each one dog-leg or GN step from a fresh linearization),
  // stopping early once one lowers S by less than final_tolerance (relative).
  int final_relinearizations = 0;
  double final_tolerance = 1e-6;
  // Regularization for those final steps (< 0: keep incremental.regularization).
  // Online BA wants it strong while few views pin each camera, weak at the end.
  double final_regularization = -1.0;
  PoseParametrization pose_parametrization = PoseParametrization::kSe3;  // SolvePoseGraphOnline only.
  std::vector<int> constant_cameras;  // SolveBalOnline: BAL camera indices held constant.
  // SolveBalOnline: before every step, each point is re-triangulated from its
  // cameras' current estimate (linear, then refined alone) and moved there
  // when that lowers its objective. A two-view point that a step flung far
  // away (or behind its cameras) sits where the robust cost is flat, and no
  // later step brings it back. A move forces that step to relinearize.
  bool retriangulate = false;
  FeedCallback progress;  // called after every step.
};

struct OnlineRun {
  std::vector<FeedStep> steps;
  Summary summary;       // the IncrementalSolver's, over all steps.
  bool failed = false;   // iSAM's early termination (summary.message says why).
  double objective = 0.0;  // S at the final estimate (sum of C, no 1/2).
};

// Feeds a pose graph one pose per update in id order, with the edges whose
// larger endpoint is that pose; pose 0 is held constant (the gauge). A new
// pose starts at the current estimate of its predecessor composed with the
// odometry edge (k-1, k) (either direction); without one, at graph.poses[k].
// `poses_out` (optional) receives the estimate, in the PoseGraph convention.
// With options.pose_parametrization == kEuler, poses, measurements and the
// prediction are converted to (x, y, z, yaw, pitch, roll) and the edges' square-root
// informations permuted from (rotation x, y, z, translation) to that order
// (rotation about x ~ roll, y ~ pitch, z ~ yaw to first order); poses_out is
// converted back to (w, t).
OnlineRun SolvePoseGraphOnline(const PoseGraph& graph, const OnlineRunOptions& options,
                               std::vector<std::array<double, 6>>* poses_out = nullptr);

// Feeds BA camera by camera: first the pair of cameras sharing the most
// points, then always the camera seeing most already-added points (ties: the
// lower index). A point enters with all its observations so far once two
// added cameras see it; later observations arrive with their camera. What
// never enters that way (cameras that see no added point, points seen by one
// added camera) joins the first final relinearization, so the result covers
// every observation as a batch solve does. `estimate` (optional)
// receives the cameras and points (points never added keep their input values).
OnlineRun SolveBalOnline(const BalProblem& bal, const OnlineRunOptions& options, BalProblem* estimate = nullptr);

// What `rise bal --solver rise|isam` runs: relinearize every camera, kSqrtCost,
// Jacobian-scaled trust region (Delta_0 = 1e4), regularization 1e-4 online
// and 1e-8 for up to 100 final relinearizations, pseudo-Huber b = 1 px.
// Measured (cost vs batch dog-leg): ladybug-49 +3.3% (1e-8 online: +47%),
// trafalgar-21 +0.01% (+23%), ladybug-49-shrink -0.000% (+0.49%).
OnlineRunOptions BalOnlineDefaults(IncrementalMethod method);

}  // namespace rise

#endif  // RISE_ONLINE_FEEDS_H_
