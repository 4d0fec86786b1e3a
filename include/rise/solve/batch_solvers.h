// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_SOLVE_BATCH_SOLVERS_H_
#define RISE_SOLVE_BATCH_SOLVERS_H_

#include "rise/core/status.h"
#include "rise/linear/linear_solver.h"
#include "rise/model/problem.h"
#include "rise/solve/summary.h"

namespace rise {

// Stopping rules shared by the batch methods (Algorithm 3's, plus Ceres's
// relative function tolerance). BA defaults follow Ceres's Solver::Options,
// so that rise and Ceres stop at comparable points.
struct StoppingCriteria {
  int max_iterations = 100;          // k_max; every attempted step counts, as in Ceres.
  double gradient_tolerance = 1e-10;  // eps1: stop when |g|_inf <= eps1 (objective units / 2).
  double parameter_tolerance = 1e-8;  // eps2: stop when |h| <= eps2 (|x| + eps2).
  // false: |h| <= eps2 (and, for dog-leg, Delta <= eps2), which is how iSAM 1.6
  // (the code behind the paper's tables) applies eps2; Algorithm 3's relative
  // test stops sphere2500 (|x| ~ 3e3) and BA at the first step.
  bool relative_parameter_tolerance = true;
  double residual_tolerance = 0.0;    // eps3: stop when |r|_inf <= eps3 (0 disables).
  double function_tolerance = 1e-6;   // stop when an accepted step lowers cost by < this fraction (0 disables).
  Status Validate() const;
};

// Settings common to the batch methods.
struct BatchSettings {
  StoppingCriteria stop;
  int num_threads = 1;  // evaluation and linear algebra; results are deterministic for a given count.
  // Trust region / damping in variables scaled by 1 / (1 + |column of J|) at
  // the first iteration (as Ceres's jacobi_scaling): BA blocks mix radians,
  // pixels of focal length and k2 ~ 1e-13, so an unscaled metric is useless.
  bool jacobian_scaling = true;
  // Recompute that scaling at every new linearization point (measured: on
  // ladybug-49 it halves dog-leg time at the same final cost); false = Ceres.
  bool rescale_every_iteration = true;
  // GN steps solve (J^T J + mu diag(J^T J)) h = -g with diag clamped to
  // [1e-6, 1e32] in scaled units: gauge and two-view depth directions stay
  // bounded (Ceres's dog-leg does the same). On a failed factorization mu
  // grows x10 up to max_regularization, then the solve fails (rank deficient).
  double regularization = 1e-8;
  // How robust kernels enter the model (rise/model/robust_kernel.h). IRLS:
  // measured on ladybug-73 with pseudo-Huber, kSqrtCost's too-stiff Hessian
  // stalls dog-leg 0.9% above Ceres LM; kIrls matches it.
  Robustification robustification = Robustification::kIrls;
  double max_regularization = 1e-2;
  LinearSolverOptions linear_solver;
  IterationCallback callback;
};

// Powell's Dog-Leg, paper Algorithm 3 with Algorithms 1 and 2.
struct DogLegOptions {
  double initial_radius = 1e4;   // Delta_0 in the scaled metric (Ceres's default); the paper uses 1.
  double max_radius = 1e16;
  double min_radius = 1e-32;     // stop (converged) once Delta falls below.
  BatchSettings settings;
  // The paper's Sec. VI values: Delta_0 = 1, eps1 = eps2 = eps3 = 0.01,
  // k_max = 500, no function tolerance, no Jacobian scaling, eps2 absolute
  // (as iSAM 1.6 implements it; see StoppingCriteria).
  static DogLegOptions PaperPreset();
  Status Validate() const;
};

// Gauss-Newton without look-ahead (the paper's baseline): every step is taken.
struct GaussNewtonOptions {
  BatchSettings settings;
  static GaussNewtonOptions PaperPreset();
  Status Validate() const;
};

// Levenberg-Marquardt, Hartley-Zisserman A6.2: (J^T J + lambda I) h = -g in
// the (scaled) variables, lambda / 10 on success, x 10 and retry on failure.
struct LevenbergMarquardtOptions {
  // BA default 1e-4 = 1 / Ceres's initial trust radius 1e4 in the same scaled
  // metric. The paper's 1e-6 (PaperPreset) is nearly undamped on BA: measured
  // on dubrovnik-16, its first GN-like steps fall into a basin 3.7% above the
  // optimum that 1e-4 avoids.
  double initial_lambda = 1e-4;
  double lambda_factor = 10.0;
  double max_lambda = 1e32;  // stop (converged) once lambda exceeds.
  BatchSettings settings;
  static LevenbergMarquardtOptions PaperPreset();
  Status Validate() const;
};

// Each Solve refines problem's free variables in place. On kFailure the
// estimate is left exactly as it was before the call.
Summary SolveDogLeg(const DogLegOptions& options, Problem* problem);
Summary SolveGaussNewton(const GaussNewtonOptions& options, Problem* problem);
Summary SolveLevenbergMarquardt(const LevenbergMarquardtOptions& options, Problem* problem);

}  // namespace rise

#endif  // RISE_SOLVE_BATCH_SOLVERS_H_
