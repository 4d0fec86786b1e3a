// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_ONLINE_FEEDS_H_
#define RISE_ONLINE_FEEDS_H_

#include <functional>
#include <string>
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
  int retriangulation_visited = 0;    // out of this many visited (points that or whose cameras moved),
  double retriangulate_time_s = 0.0;  // in this long (not part of update.time_s).
  double register_time_s = 0.0;       // staging the new camera and points (register_cameras), not part of update.time_s.
  UpdateSummary update;
};
using FeedCallback = std::function<void(const FeedStep&)>;

// How SolvePoseGraphOnline parametrizes poses.
enum class PoseParametrization {
  kSe3,    // Manifold::kSe3 (w, t), Se3BetweenFactor: rise's own.
  kEuler,  // iSAM 1.6's: Manifold::kEuclidean (x, y, z, yaw, pitch, roll),
           // EulerPose3BetweenFactor (rise/model/euler_pose_factors.h). Gimbal lock included.
};
// "se3" / "euler" and back; InvalidArgument naming the valid names otherwise.
Result<PoseParametrization> ParsePoseParametrization(const std::string& name);
const char* PoseParametrizationName(PoseParametrization p);

// What the final relinearizations after the last item are.
enum class FinalRefinement {
  kRelinearizations,  // IncrementalSolver::Relinearize(): RISE (or iSAM) steps from fresh linearizations.
  kBatchDogLeg,       // IncrementalSolver::RefineInBatch(): batch dog-leg iterations (Schur, IRLS, batch stopping rules).
};

// The defaults are online BA's, what `rise bal --solver rise` runs (measured
// in docs/benchmarks.md): IncrementalOptions' defaults, pseudo-Huber b = 1 px,
// re-triangulation of what moved, cameras registered against the estimate,
// then up to 100 batch dog-leg iterations (regularization 1e-8). PoseGraph()
// is what SolvePoseGraphOnline starts from in `rise posegraph` and `rise spheres`.
struct OnlineRunOptions {
  IncrementalOptions incremental;
  RobustKernel kernel{LossType::kPseudoHuber, 1.0, KernelMode::kPerBlock};
  // After the last item, up to this many relinearizations of everything,
  // stopping early once one lowers S by less than final_tolerance (relative).
  int final_relinearizations = 100;
  double final_tolerance = 1e-6;
  FinalRefinement final_refinement = FinalRefinement::kBatchDogLeg;
  // kBatchDogLeg: re-triangulation (when on) between rounds of this many
  // batch iterations (IncrementalSolver's RefineInRounds).
  int final_round_iterations = 5;
  // Regularization for those final steps (< 0: keep incremental.regularization).
  // Online BA wants it strong while few views pin each camera, weak at the end.
  double final_regularization = 1e-8;
  PoseParametrization pose_parametrization = PoseParametrization::kSe3;  // SolvePoseGraphOnline only.
  std::vector<int> constant_cameras;  // SolveBalOnline: BAL camera indices held constant.
  // SolveBalOnline: before every step, each point that moved, or one of whose
  // cameras moved, since the last pass is re-triangulated from its cameras'
  // current estimate (linear, then refined alone) and moved there when that
  // lowers its objective. A two-view point that a step flung far away (or
  // behind its cameras) sits where the robust cost is flat, and no later step
  // brings it back. A moved point's factors are relinearized by the next step.
  bool retriangulate = true;
  // ... and moved only when that lowers its objective by more than this
  // fraction (0: any decrease); see MoveIfBetter. Only points whose mean
  // objective per observation exceeds retriangulate_min_objective (cached,
  // no evaluation) are tried: a point that fits cannot have been flung.
  double retriangulate_min_gain = 0.5;
  double retriangulate_min_objective = 2.0;
  // SolveBalOnline: a new camera is first registered against the points
  // already estimated (its file value refined alone over them), and its new
  // points are triangulated from the cameras' estimates, as an online SfM
  // does: the file's values are in the file's frame, which the online
  // estimate drifts away from (gauge), and enter far from it.
  bool register_cameras = true;
  FeedCallback progress;  // called after every step.

  // InvalidArgument naming the first bad field (incremental's included).
  // The Solve*Online functions check it and return a failed run, never abort.
  Status Validate() const;
  // Pose graphs: IncrementalOptions::PoseGraph(), no kernel, no final steps
  // (kRelinearizations when asked for), no re-triangulation or registration.
  static OnlineRunOptions PoseGraph();
};

struct OnlineRun {
  std::vector<FeedStep> steps;
  Summary summary;       // the IncrementalSolver's, over all steps.
  bool failed = false;   // iSAM's early termination (summary.message says why).
  double objective = 0.0;  // S at the final estimate (sum of C, no 1/2).
  int factors = 0;         // factors the solver holds at the end (the observations that entered).
};

// Feeds a pose graph one pose per update in id order, with the edges whose
// larger endpoint is that pose; pose 0 is held constant (the gauge; in a
// graph of several parts, each part's first pose: PoseGraphComponents). A new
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

}  // namespace rise

#endif  // RISE_ONLINE_FEEDS_H_
