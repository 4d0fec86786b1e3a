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
#include "rise/solve/summary.h"

namespace rise {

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

struct IncrementalOptions {
  IncrementalMethod method = IncrementalMethod::kRise;
  double initial_radius = 1.0;  // Delta_0 (the paper's value).
  double max_radius = 1e16;
  // Relinearize (and reorder, and factor from scratch) on every N-th update;
  // 1 relinearizes every time. The paper used 100.
  int relinearize_every = 100;
  IncrementalOrdering ordering = IncrementalOrdering::kConstrainedColamd;
  // How kernels enter the linear model. kSqrtCost: the residual is sqrt(C)
  // with its exact Jacobian (|d|^2 is the objective itself, as in iSAM).
  Robustification robustification = Robustification::kSqrtCost;
  // Levenberg-style regularization, the incremental analogue of the batch
  // solvers' mu diag(J^T J): each column gets a prior row sqrt(mu J_i.J_i) e_i
  // (J_i from the rows it entered with; from all rows at a relinearization).
  // 0 = none (the paper; pose graphs with a fixed first pose). BA needs it:
  // its 7-DoF gauge and two-view depths are otherwise singular.
  double regularization = 0.0;
  // Trust region in variables scaled by 1 / (1 + |J e_i|) (Ceres's jacobi
  // scaling, from R's column norms at each update). BA needs it: its blocks
  // mix radians, pixels of focal length and k2; the paper (pose graphs) does not.
  bool jacobian_scaling = false;
  // R counts as singular when min |R_ii| <= tolerance * max |R_ii|.
  double singular_tolerance = 1e-12;
  // On a failed factorization at a relinearization RISE retries with
  // J^T J + mu I, mu = damping_start * max diag, x100 up to damping_max (and
  // reports it); iSAM never damps: it stops with an early-termination failure.
  double damping_start = 1e-10;
  double damping_max = 1e-2;
  int num_threads = 1;  // objective and relinearization; deterministic per count.
  Status Validate() const;
};

// What one Update did.
struct UpdateSummary {
  int update = 0;            // 1-based index of this update.
  int new_variables = 0;
  int new_factors = 0;
  bool relinearized = false;
  bool damped = false;       // the relinearization needed damping (RISE only).
  int rows_touched = 0;      // rows of R rotated by Givens (all rows on a relinearization).
  long long r_nonzeros = 0;
  StepKind step_kind = StepKind::kNone;
  bool accepted = false;     // iSAM: always true unless failed.
  double rho = 0.0;          // gain ratio, eq. (23) (reported for iSAM too).
  double radius = 0.0;       // Delta after Algorithm 2 (0 for iSAM).
  double step_norm = 0.0;
  double objective = 0.0;    // S at the estimate after this update (sum of C, no 1/2).
  bool failed = false;       // iSAM: singular R (early termination); either: non-finite state.
  std::string message;
  double time_s = 0.0;             // the whole update.
  double linearize_time_s = 0.0;   // new factors' rows, or every factor on a relinearization.
  double factor_time_s = 0.0;      // Givens, or ordering + Cholesky on a relinearization.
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
// ratio compares S there with S at the proposal, as Algorithm 4 does.
class IncrementalSolver {
 public:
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
  bool failed() const { return failed_; }
  // The whole run: method, termination (kNoConvergence: usable after every
  // update; kFailure after an early termination), totals; one IterationRecord
  // per update (cost = S / 2, as everywhere).
  const Summary& summary() const { return summary_; }
  const std::vector<UpdateSummary>& updates() const { return updates_; }
  const IncrementalOptions& options() const { return options_; }
  // Moves an estimated variable (e.g. a re-triangulated point) to `values`;
  // the objective follows at once, and the next step relinearizes so that R,
  // d and g describe the moved estimate.
  void SetValues(int variable, const double* values);
  // Takes effect from the next relinearization (and for new columns at once),
  // e.g. weaker regularization for final relinearizations than online.
  void set_regularization(double regularization);

 private:
  struct State;
  UpdateSummary Step(bool force_relinearize);
  IncrementalOptions options_;
  Problem problem_;
  std::unique_ptr<State> state_;
  double objective_ = 0.0;
  bool failed_ = false;
  Summary summary_;
  std::vector<UpdateSummary> updates_;
};

// Final relinearizations after the last data: `step` relinearizes once (e.g.
// after re-triangulating) and returns its summary; it runs up to `max_steps`
// times, until an accepted step lowers S by less than `tolerance` relative
// or S = 0 (true: converged), a step fails, or the solver has failed.
bool RelinearizeUntilConverged(IncrementalSolver* solver, int max_steps, double tolerance,
                               const std::function<UpdateSummary()>& step);

}  // namespace rise

#endif  // RISE_SOLVE_INCREMENTAL_H_
