// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_SOLVE_INCREMENTAL_H_
#define RISE_SOLVE_INCREMENTAL_H_

#include <functional>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "rise/core/status.h"
#include "rise/model/problem.h"
#include "rise/solve/batch_solvers.h"
#include "rise/solve/covariance.h"
#include "rise/solve/summary.h"

namespace rise {

namespace internal {
class IncrementalInspector;
}

// RISE (paper Algorithm 4) or the iSAM baseline: one loop, one data structure;
// iSAM always takes h = h_gn.
enum class IncrementalMethod { kRise, kIsam };
const char* IncrementalMethodName(IncrementalMethod method);

// Variable ordering chosen at each relinearization (new variables are always
// appended at the end between relinearizations).
enum class IncrementalOrdering {
  kConstrainedColamd,  // CCOLAMD with the newest variables last: later Givens passes stay short.
  kColamd,             // COLAMD over all variables (the original iSAM's choice).
  kNatural,            // variable id order (tests, tiny problems).
};

// Which square-root factor holds the linear model (rise/linear/).
enum class IncrementalFactorization {
  kAuto,       // kSchur when the first update has points to eliminate and no factor touches two; else kRowSparse.
  kRowSparse,  // SquareRootFactor: Givens rows, full relinearizations only (pose graphs, the paper's iSAM).
  kSchur,      // SchurSquareRootFactor: points eliminated first, dense root, fluid relinearization (BA).
};
const char* IncrementalFactorizationName(IncrementalFactorization factorization);

// A threshold per kind of variable, in the trust-region metric: the largest
// |step_i| / s_i over a variable's components (s: the Jacobian scaling, so
// about the change of the whitened residuals it causes).
struct VariableThresholds {
  VariableThresholds() = default;
  // Shared intrinsics take `other` unless given their own.
  VariableThresholds(double point_threshold, double other_threshold)
      : point(point_threshold), other(other_threshold), intrinsics(other_threshold) {}
  VariableThresholds(double point_threshold, double other_threshold, double intrinsics_threshold)
      : point(point_threshold), other(other_threshold), intrinsics(intrinsics_threshold) {}
  double For(VariableRole role) const {
    return role == VariableRole::kPoint ? point : role == VariableRole::kIntrinsics ? intrinsics : other;
  }

  double point = 0.0;       // VariableRole::kPoint.
  double other = 0.0;       // cameras, poses, the rest.
  double intrinsics = 0.0;  // VariableRole::kIntrinsics.
};

// The defaults are online bundle adjustment's (a camera or view per update:
// what `rise bal --solver rise` and `rise sfm` run, measured in
// docs/benchmarks.md); PoseGraph() is what `rise posegraph` and `rise
// spheres` run, the paper's settings plus two measured relinearization rules.
struct IncrementalOptions {
  IncrementalMethod method = IncrementalMethod::kRise;
  // Delta_0 in the scaled metric, as the batch dog-leg (Ceres's default); the paper's is 1.
  double initial_radius = 1e4;
  double max_radius = 1e16;
  // Relinearize everything (and reorder, and factor from scratch) on every
  // N-th update; 1 relinearizes every time, 0 only when forced or when fluid
  // relinearization would touch full_relinearization_fraction of the factors.
  // The paper used 100 (PoseGraph()). BA relinearizes what moved, and all of
  // it every 10 cameras: fluidly alone, the linearization points went stale
  // and the online estimate ended 1.2-2.7x above the batch optimum on the
  // staged BAL problems (1.01-1.28x with it; docs/benchmarks.md).
  int relinearize_every = 10;
  IncrementalOrdering ordering = IncrementalOrdering::kConstrainedColamd;  // kRowSparse only.
  // kRowSparse: relinearize (and so reorder) before the period is up once the
  // Givens work that the aging ordering added since the last relinearization
  // (each update's rotated entries beyond the mean of the first five after
  // it) passes this many times what that relinearization cost (counted:
  // Cholesky flops and assembled nonzeros, in rotated-entry units). Loop
  // closures to old places land far from the end of R; a fresh ordering
  // brings their paths back (1: the ski-rental rule). 0: the period only
  // (the paper). With the model test below, 1 took parking-garage from
  // 19.6 s to 15.8 s and left sphere2500 and torus3D as they were; on
  // short-range loops it can cost (docs/benchmarks.md).
  double reorder_work_ratio = 1.0;
  // kRowSparse, RISE, kSqrtCost, no robust kernel: relinearize at the next
  // update once the linear model's S at the accepted estimate,
  // S(x_lin) - (|d|^2 - |d - R h|^2), is off the true S by more than this
  // fraction of S (floored at an exact fit's 1e-16 per residual row). A loop
  // closure that moves much of the graph leaves the model stale until the
  // period is up; this brings parking-garage within 1e-4 of batch. Under a
  // kernel the rescaled residual is itself nonlinear at the kernel's scale,
  // so the model misses S whatever its age (rise spheres relinearized at
  // most updates, 4x the time): the test is off for problems with kernels.
  // 0: the period only (the paper). The fluid kSchur system has
  // relinearize_threshold instead.
  double relinearize_model_error = 1e-3;
  // kConstrainedColamd: the variables touched by the factors of this many
  // latest updates are ordered last (1: about the newest only, the paper's).
  int ordering_window = 50;
  // BA: points eliminated first, a dense root of cameras, so a camera appended
  // after its points causes no fill across them (the row-sparse R had to be
  // relinearized at every camera: 40 s vs 6 s on ladybug-49-shrink).
  IncrementalFactorization factorization = IncrementalFactorization::kSchur;
  // Fluid relinearization (kSchur; iSAM2's relinearizeThreshold): before each
  // update, a variable whose accumulated step from its linearization point
  // changes its factors' whitened residuals by more than this, RMS per factor
  // (the metric above over sqrt(its number of factors)), moves its
  // linearization point to the estimate, and only its factors are
  // linearized again. Infinity turns it off; 0 relinearizes every variable
  // that moved. With kIrls BA measured best at 16 px (scaled metric, per
  // factor): on the BAL ladder 8 cost time with no gain, 32 ended ladybug-73
  // at +0.96% after 91 final iterations (docs/benchmarks.md). The kSqrtCost
  // model is nonlinear at the kernel's scale (at 16 it ended ladybug-73 at 9x
  // the batch cost): it needs 0.5 (PoseGraph()'s). Intrinsics shared by every
  // view of a camera take 4: their RMS is diluted by the many observations
  // near the image centre that k1 hardly moves, and a stale k1 or f skews
  // every camera's Jacobians. At 16, `rise sfm` on Sceaux (no calibration)
  // held k1 at -0.07 through the online phase against its -0.16, and kept
  // 20694 observations against 26298 at 4 (docs/benchmarks.md). Relinearizing
  // them touches every factor, so it is a full relinearization.
  VariableThresholds relinearize_threshold{16.0, 16.0, 4.0};
  // Wildfire (kSchur): a proposal moves a variable only where its step
  // differs from the accepted one by more than this; the rest keep their
  // estimate, so only the factors of what moved are evaluated again. The
  // gain ratio uses the exact model reduction of the step taken. 0 moves
  // every variable whose step changed (kRowSparse always does).
  VariableThresholds wildfire_threshold{0.1, 0.1};
  // Partial back-substitution (kRowSparse; ISAM2's wildfire on R's rows):
  // each update solves again only the rows Givens rotated, and the rows that
  // read an h_j whose change since it was last propagated moves its whitened
  // residuals by more than this, |dh_j| (1 + |R e_j|). The rest keep their
  // step, so a Gauss-Newton step moves (and evaluates) only what changed; a
  // full relinearization solves everything. 0: every row, R^-1 d to rounding.
  // 0.03 keeps sphere2500's online objective as close to the every-row
  // solve's as 0.1 did when reached rows were re-read in full.
  VariableThresholds back_substitution_threshold{0.03, 0.03};
  // Local steps (kSchur; COLMAP's local BA inside RISE): an update that
  // brings new factors, and does not relinearize everything, steps only on
  // its new root variables (cameras), the local_cameras older ones that share
  // the most points with its new factors' points (COLMAP's local BA takes
  // 6), and every point those see; the rest keep their estimate. The step is
  // the dog-leg on the model of that conditional problem, from the estimate,
  // and reads S without refactoring the root, so an update costs what it
  // frees, not the map. A local set with more than half the points steps
  // globally instead (dubrovnik-16: each camera sees thousands). 0: every
  // update steps on everything (the paper; PoseGraph()).
  int local_cameras = 6;
  // Local steps: every N-th update (and one that cannot be local, e.g. with
  // nothing new) steps on every variable, from the estimate once a local
  // step has moved it (from x_lin until then, and at full relinearizations,
  // where the two are one). BA's soft modes drift under local steps alone:
  // on ladybug-73 new cameras registered with k1 near -0.2 and the run ended
  // at +412% of batch dog-leg; with a global step every 5, at -0.02%
  // (docs/benchmarks.md).
  int global_step_every = 5;
  // Fluid relinearization that would touch more than this fraction of the
  // factors relinearizes everything instead.
  double full_relinearization_fraction = 0.5;
  // How kernels enter the linear model. kSqrtCost: the residual is sqrt(C)
  // with its exact Jacobian (|d|^2 is the objective itself, as in iSAM).
  // kIrls (BA): weights frozen at the linearization point still majorize the
  // concave kernel, so a stale linearization stays a safe model.
  Robustification robustification = Robustification::kIrls;
  // Levenberg-style regularization, the incremental analogue of the batch
  // solvers' mu diag(J^T J): each column gets a prior row sqrt(mu J_i.J_i) e_i
  // (J_i from the rows it entered with; from all rows at a relinearization).
  // 0 = none (the paper; pose graphs with a fixed first pose). BA needs it:
  // its 7-DoF gauge and two-view depths are otherwise singular; 1e-4 keeps
  // the steps sane while few views pin each camera.
  double regularization = 1e-4;
  // Trust region in variables scaled by 1 / (1 + |J e_i|) (Ceres's jacobi
  // scaling, from R's column norms at each update). BA needs it: its blocks
  // mix radians, pixels of focal length and k2; the paper (pose graphs) does not.
  bool jacobian_scaling = true;
  // R counts as singular when min |R_ii| <= tolerance * max |R_ii|.
  double singular_tolerance = 1e-12;
  // On a failed factorization at a relinearization RISE retries with
  // J^T J + mu I, mu = damping_start * max diag, x100 up to damping_max (and
  // reports it); iSAM never damps: it stops with an early-termination failure.
  double damping_start = 1e-10;
  double damping_max = 1e-2;
  int num_threads = 1;  // objective and relinearization; deterministic per count.
  Status Validate() const;
  // Pose graphs (one pose per update): the paper's Delta_0 = 1, relinearization
  // every 100 updates, kSqrtCost, no scaling or regularization, kAuto
  // factorization (row-sparse R), with reorder_work_ratio and
  // relinearize_model_error on and relinearize_threshold 0.5.
  static IncrementalOptions PoseGraph();
};

// What one Update did.
struct UpdateSummary {
  int update = 0;            // 1-based index of this update.
  int new_variables = 0;
  int new_factors = 0;
  bool relinearized = false;
  bool model_stale = false;  // RISE: the linear model missed S by relinearize_model_error; the next update relinearizes.
  bool damped = false;       // the relinearization needed damping (RISE only).
  int rows_touched = 0;      // rows of R rotated by Givens (all rows on a relinearization).
  int rows_solved = 0;       // kRowSparse: rows of R back-substituted (all rows on a full solve).
  long long r_nonzeros = 0;
  StepKind step_kind = StepKind::kNone;
  bool accepted = false;     // iSAM: always true unless failed.
  double rho = 0.0;          // gain ratio, eq. (23) (reported for iSAM too).
  double radius = 0.0;       // Delta after Algorithm 2 (0 for iSAM).
  bool degenerate_step = false;  // RISE: a zero or rounding-level step; Delta left unchanged.
  double step_norm = 0.0;
  double objective = 0.0;    // S at the estimate after this update (sum of C, no 1/2).
  bool failed = false;       // iSAM: singular R (early termination); either: non-finite state.
  std::string message;
  // What the update touched (the cost of what changed).
  int variables_relinearized = 0;  // linearization points moved (every free variable on a full relinearization).
  int factors_linearized = 0;      // new factors plus relinearized ones.
  int points_eliminated = 0;       // kSchur: point blocks updated (eliminated again, or folded),
  int points_folded = 0;           // kSchur: of which new rows entered by Givens rotations alone.
  int root_refactored = 0;         // kSchur: trailing root columns refactored.
  bool local_step = false;         // kSchur, local_cameras: the step freed only the local variables.
  int local_variables = 0;         // local step: the variables it freed (cameras and points).
  int variables_moved = 0;         // variables the proposal moved.
  int factors_evaluated = 0;       // factors evaluated at the proposal.
  double time_s = 0.0;             // the whole update.
  double linearize_time_s = 0.0;   // new and relinearized factors' rows (and J^T J on a row-sparse relinearization).
  double factor_time_s = 0.0;      // Givens, ordering + Cholesky, or point elimination + root Cholesky.
  double eliminate_time_s = 0.0;   // kSchur, part of factor_time_s: point blocks and their update of the root.
  double root_time_s = 0.0;        // kSchur, part of factor_time_s: Cholesky of the reduced camera system.
  double solve_time_s = 0.0;       // back-substitution, R g, the dog-leg step.
  double evaluate_time_s = 0.0;    // the true objective at the proposed estimate.
};

// Online least squares: add variables and factors, then Update() once per time
// step. The estimate is always available (problem().parameters()).
//
//   IncrementalSolver rise(options);
//   int x = rise.AddVariable(Manifold::kSe3, VariableRole::kPose, init, 6);
//   rise.AddFactor(std::make_unique<Se3BetweenFactor>(...), kernel);
//   UpdateSummary s = rise.Update();
//
// Between relinearizations every factor stays linearized at the point where
// it entered (old variables at the last linearization point, new ones at
// their initial values); the step h is relative to that point and the gain
// ratio compares S there with S at the proposal, as Algorithm 4 does. With
// local steps (IncrementalOptions::local_cameras) a step frees part of the
// variables and starts from the estimate, and its gain ratio from S there.
class IncrementalSolver {
 public:
  // Invalid options never abort: status() names the bad field and the solver
  // is failed from the start (every Update refused with that message).
  explicit IncrementalSolver(const IncrementalOptions& options);
  ~IncrementalSolver();
  IncrementalSolver(const IncrementalSolver&) = delete;
  IncrementalSolver& operator=(const IncrementalSolver&) = delete;

  // Staged until the next Update (their ids are final). Initial values may be
  // changed through mutable_problem() until then; constant variables are
  // never estimated (set them before their first Update).
  int AddVariable(Manifold manifold, VariableRole role, const double* values, int dim);
  int AddFactor(std::unique_ptr<Factor> factor, const RobustKernel& kernel = RobustKernel());
  void SetConstant(int variable, bool constant);

  // One time step of Algorithm 4 with everything staged since the last call.
  // After a failure (iSAM's early termination) further updates are refused
  // with the same message; the estimate is the last one before it.
  UpdateSummary Update();
  // A relinearization step now, with no new data (e.g. after the last view).
  UpdateSummary Relinearize();

  const Problem& problem() const { return problem_; }
  Problem* mutable_problem() { return &problem_; }
  const std::vector<double>& estimate() const { return problem_.parameters(); }
  double objective() const { return objective_; }  // S at the estimate.
  // S of one incorporated factor at the estimate (cached: no evaluation).
  double factor_objective(int factor) const;
  bool failed() const { return failed_; }
  // OK, or InvalidArgument naming the first bad field of the options given.
  const Status& status() const { return options_status_; }
  // The whole run: method, termination (kNoConvergence: usable after every
  // update; kFailure after an early termination), totals; one IterationRecord
  // per update (cost = S / 2, as everywhere).
  const Summary& summary() const { return summary_; }
  const std::vector<UpdateSummary>& updates() const { return updates_; }
  const IncrementalOptions& options() const { return options_; }
  // Moves an estimated variable (e.g. a re-triangulated point) to `values`;
  // the objective follows at once. The next update relinearizes its factors
  // at the moved estimate (kSchur), or everything (kRowSparse).
  void SetValues(int variable, const double* values);
  // Takes a factor out (ISAM2's removeFactorIndices), e.g. an observation
  // that turned out an outlier; the objective drops its S_f at once and the
  // next update's model is that of a problem that never had it: kSchur
  // eliminates its point again and updates the root by difference, kRowSparse
  // relinearizes fully. A point left without factors stays where it is.
  // Fails on an unknown or already removed id, changing nothing.
  Status RemoveFactor(int factor);
  // Takes effect from the next relinearization (and for new columns at once),
  // e.g. weaker regularization for final relinearizations than online.
  void set_regularization(double regularization);

  // Batch dog-leg iterations over every factor from the current estimate
  // (Schur complement, the batch stopping rules of `options`), e.g. after the
  // last data: online BA's final relinearizations. Anything staged enters
  // the batch too. Each iteration counts as one
  // more update (relinearized) in updates() and summary() and is passed to
  // `progress`; the next Update relinearizes everything. Returns the batch
  // solve's Summary (on kFailure the estimate is as before it).
  Summary RefineInBatch(const DogLegOptions& options,
                        const std::function<void(const UpdateSummary&)>& progress = nullptr);

  // The update whose accepted step last moved the variable's estimate (its
  // arrival update for a new one; for SetValues, the number of updates done
  // then), so callers can visit only what moved since a given update.
  int last_moved(int variable) const;
  // The factorization in use (kAuto until the first update).
  IncrementalFactorization factorization() const;
  // Marginal covariances after any update (rise/solve/covariance.h). With the
  // row-sparse factor they come from R itself, the model at the linearization
  // point (with its regularization and damping rows, if any), at no
  // refactorization; otherwise, or when R cannot serve (stale, or a gauge
  // other than the constant variables), from a fresh factorization at the
  // estimate. Covariance::source says which. Staged variables are refused.
  Result<Covariance> ComputeCovariance(const std::vector<int>& variables = {},
                                       const CovarianceOptions& options = CovarianceOptions()) const;

 private:
  friend class internal::IncrementalInspector;
  struct State;
  struct Proposal;
  UpdateSummary Step(bool force_relinearize);
  void EnsureSystem();  // the factorization is chosen at the first update.
  // The phases of one update, in order; the RISE/iSAM policy lives in
  // ComputeStep (dog-leg or GN) and Conclude (accept or reject).
  void AddNewColumns(UpdateSummary* u);
  bool PlanRelinearization(bool force, std::vector<int>* variables, std::vector<int>* factors);
  Status RelinearizeAll(UpdateSummary* u);
  Status FoldAndRelinearize(const std::vector<int>& variables, const std::vector<int>& factors, UpdateSummary* u);
  // Local steps (IncrementalOptions::local_cameras): the variables the step
  // frees this update, chosen before the fold. True when the step is taken
  // from the estimate: local, or global after a local one.
  bool PlanLocalStep();
  Status ComputeStep(Proposal* p, UpdateSummary* u);
  // The dog-leg (or GN) step on the local variables from the estimate;
  // false (in *local) when their model is singular: the caller steps globally.
  Status ComputeLocalStep(Proposal* p, UpdateSummary* u, bool* local);
  // The dog-leg on every variable from the estimate (with local steps on).
  Status ComputeStepFromEstimate(Proposal* p, UpdateSummary* u);
  // No variable moves beyond 16 ulps of its size by the step `to` (or to -
  // *from), over every variable or (local) the local step's alone.
  bool AtRoundingLevel(const Eigen::VectorXd& to, const Eigen::VectorXd* from = nullptr, bool local = false) const;
  void EvaluateProposal(Proposal* p, UpdateSummary* u);
  Status Conclude(Proposal* p, UpdateSummary* u);
  void Record(const Proposal& p, UpdateSummary* u);
  UpdateSummary Fail(const std::string& message, UpdateSummary u);
  IncrementalOptions options_;
  Status options_status_;
  Problem problem_;
  std::unique_ptr<State> state_;
  double objective_ = 0.0;
  bool failed_ = false;
  Summary summary_;
  std::vector<UpdateSummary> updates_;
};

// Final refinement in rounds of batch dog-leg iterations (RefineInBatch):
// after each round `prepare` runs (e.g. re-triangulation of points that a
// step flung where the robust cost is flat, which no step brings back) and
// returns how many variables it moved (the caller runs it before the
// first). A round takes up to round_iterations
// of options.settings.stop.max_iterations in all, from the trust radius the
// last one ended with; once prepare moves nothing, the rest runs as one
// round. Converged: a round met the batch stopping rules and prepare then
// moved nothing (or had stopped moving anything before it).
struct RefinementRounds {
  bool converged = false;
  int rounds = 0;
  int iterations = 0;
  Summary last;  // the last round's batch summary.
};
RefinementRounds RefineInRounds(IncrementalSolver* solver, const DogLegOptions& options, int round_iterations,
                                const std::function<int()>& prepare,
                                const std::function<void(const UpdateSummary&)>& progress = nullptr);

// Final relinearizations after the last data: `step` relinearizes once (e.g.
// after re-triangulating) and returns its summary; it runs up to `max_steps`
// times, until an accepted step lowers S by less than `tolerance` relative
// or S = 0 (true: converged), a step fails, or the solver has failed.
bool RelinearizeUntilConverged(IncrementalSolver* solver, int max_steps, double tolerance,
                               const std::function<UpdateSummary()>& step);

}  // namespace rise

#endif  // RISE_SOLVE_INCREMENTAL_H_
