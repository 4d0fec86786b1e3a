// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_SOLVE_METHOD_H_
#define RISE_SOLVE_METHOD_H_

#include <string>
#include <vector>

#include "rise/core/status.h"
#include "rise/linear/linear_solver.h"
#include "rise/model/problem.h"
#include "rise/model/robust_kernel.h"
#include "rise/solve/incremental.h"
#include "rise/solve/summary.h"

namespace rise {

// Every method rise solves with: its batch methods, Ceres's as the reference,
// and the incremental ones, which are fed a step at a time (rise/online/solve.h).
enum class Method {
  kDogLeg,                   // "dogleg": Powell's Dog-Leg (SolveDogLeg).
  kGaussNewton,              // "gn": Gauss-Newton (SolveGaussNewton).
  kLevenbergMarquardt,       // "lm": Levenberg-Marquardt (SolveLevenbergMarquardt).
  kCeresLevenbergMarquardt,  // "ceres-lm": Ceres's LM (SolveWithCeres).
  kCeresDogLeg,              // "ceres-dogleg": Ceres's traditional dog-leg.
  kRise,                     // "rise": RISE, paper Algorithm 4 (IncrementalSolver).
  kIsam,                     // "isam": the iSAM baseline (IncrementalSolver).
};

// Every Method, in the enum's order.
const std::vector<Method>& AllMethods();
// The name the commands take: "dogleg", "gn", "lm", "ceres-lm", "ceres-dogleg", "rise", "isam".
const char* MethodName(Method method);
// The method of that name; InvalidArgument listing the valid names otherwise.
Result<Method> ParseMethod(const std::string& name);
// RISE and iSAM: online, one step per new piece of data; the rest are batch.
bool IsIncremental(Method method);
// ceres-lm and ceres-dogleg: Ceres's solvers, for reference (BA only).
bool IsCeres(Method method);
// RISE or iSAM for IncrementalOptions::method; `method` must be incremental.
IncrementalMethod IncrementalMethodOf(Method method);

// What every batch method takes; the rest are each method's defaults for
// BA (rise/solve/batch_solvers.h), or the paper's with paper_preset.
struct SolveOptions {
  Method method = Method::kDogLeg;
  // rise's batch methods: their PaperPreset() (Sec. VI: Delta_0 = 1, eps = 0.01
  // with eps2 absolute, k_max = 500, lambda_0 = 1e-6, no Jacobian scaling).
  bool paper_preset = false;
  int max_iterations = -1;  // k_max; -1: the preset's (100 for BA, 500 for the paper's).
  int num_threads = 1;      // results are deterministic for a given count.
  LinearSolverOptions linear_solver;  // rise's batch methods (Ceres's choose their own).
  Robustification robustification = Robustification::kIrls;  // rise's batch methods (see BatchSettings).
  IterationCallback callback;  // after every iteration; may be empty.
  // OK, or InvalidArgument naming the bad field of the method's options.
  Status Validate() const;
};

// Refines problem's free variables with a batch method, in place. On
// kFailure (invalid options, an incremental method, numerical trouble) the
// estimate is left exactly as it was and summary.message says why.
Summary Solve(const SolveOptions& options, Problem* problem);

}  // namespace rise

#endif  // RISE_SOLVE_METHOD_H_
