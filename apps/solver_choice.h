// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_APPS_SOLVER_CHOICE_H_
#define RISE_APPS_SOLVER_CHOICE_H_

#include <string>

#include "rise/core/status.h"
#include "rise/linear/linear_solver.h"
#include "rise/model/problem.h"
#include "rise/solve/summary.h"

namespace rise::app {

// What the command line chose; the same for `rise bal` and `rise bench`.
struct SolverChoice {
  std::string solver = "dogleg";
  int max_iterations = 100;
  int threads = 1;
  LinearSolverType linear_solver = LinearSolverType::kSchur;
  // The paper's Sec. VI settings (Delta_0 = 1, eps = 0.01, k_max = 500, lambda_0 = 1e-6,
  // no Jacobian scaling) instead of the BA defaults; rise's own solvers only.
  bool paper_preset = false;
};

// Runs the chosen method with its BA defaults (unknown name: InvalidArgument).
Result<Summary> RunSolver(const SolverChoice& choice, Problem* problem, const IterationCallback& callback);
int DefaultThreads();

}  // namespace rise::app

#endif  // RISE_APPS_SOLVER_CHOICE_H_
