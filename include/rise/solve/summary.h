// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_SOLVE_SUMMARY_H_
#define RISE_SOLVE_SUMMARY_H_

#include <functional>
#include <string>
#include <vector>

namespace rise {

enum class TerminationType {
  kConverged,      // a stopping criterion (eps1, eps2, eps3, function tolerance) was met.
  kNoConvergence,  // k_max reached: the estimate is usable but not converged.
  kFailure,        // numerical failure (rank-deficient system, non-finite values); estimate unchanged.
};
const char* TerminationTypeName(TerminationType type);

// Which step a trust-region iteration took (Algorithm 1's three branches), or LM / GN.
enum class StepKind { kGaussNewton, kSteepestDescent, kBlend, kLevenbergMarquardt, kNone };
const char* StepKindName(StepKind kind);

// One iteration, the same fields for every method (Ceres included).
struct IterationRecord {
  int iteration = 0;
  double cost = 0.0;             // 0.5 * objective after this iteration (Ceres's cost).
  double cost_change = 0.0;      // decrease of cost achieved by the step (0 if rejected).
  double gradient_max_norm = 0.0;  // |g|_inf at the iterate the step was computed from.
  double step_norm = 0.0;        // |h| in the trust-region metric.
  double radius = 0.0;           // Delta (dog-leg) or lambda (LM) used for the step; 0 for GN.
  double rho = 0.0;              // gain ratio, eq. (23).
  bool accepted = false;
  StepKind step_kind = StepKind::kNone;
  double iteration_time_s = 0.0;
  double cumulative_time_s = 0.0;
};

// Called after each iteration; returning false stops the solver (kConverged is
// not claimed: the termination is kNoConvergence with message "stopped by callback").
using IterationCallback = std::function<bool(const IterationRecord&)>;

// What a solve did. Starts as "not run": kFailure, "Solve() was not called", counts -1.
struct Summary {
  std::string method;
  TerminationType termination = TerminationType::kFailure;
  std::string message = "Solve() was not called";
  std::vector<std::string> warnings;  // e.g. under-determined points, regularization increases.
  double initial_cost = -1.0;
  double final_cost = -1.0;
  int iterations = -1;
  int accepted_steps = -1;
  int linear_solves = -1;
  int num_threads = 1;
  double total_time_s = -1.0;
  double linearize_time_s = 0.0;     // residuals + Jacobians.
  double linear_solve_time_s = 0.0;  // normal equations / QR.
  double evaluate_time_s = 0.0;      // objective at proposed points.
  std::vector<IterationRecord> records;

  bool IsSolutionUsable() const { return termination != TerminationType::kFailure; }
  // One line: method, termination, costs, iterations, time.
  std::string BriefReport() const;
};

}  // namespace rise

#endif  // RISE_SOLVE_SUMMARY_H_
