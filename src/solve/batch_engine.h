// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_SRC_SOLVE_BATCH_ENGINE_H_
#define RISE_SRC_SOLVE_BATCH_ENGINE_H_

#include <memory>
#include <vector>

#include <Eigen/Core>

#include "rise/linear/block_jacobian.h"
#include "rise/linear/linear_solver.h"
#include "rise/solve/batch_solvers.h"

namespace rise::internal {

// The linearization state the three batch methods share: J and r at the
// current estimate, g = J^T r, the Jacobian scaling (the trust-region metric),
// and the linear solver. Objective units throughout (S = |r|^2, cost = S / 2).
class BatchEngine {
 public:
  BatchEngine(Problem* problem, const BatchSettings& settings);

  // J, r, g at the problem's current estimate. `known_objective` (>= 0) is the
  // objective there when the caller already evaluated it (saves a pass).
  Status Linearize(Summary* summary, double known_objective = -1.0);
  // Regularized GN step (J^T J + mu diag) h = -g, escalating mu on failure.
  Status SolveGaussNewton(Eigen::VectorXd* h, Summary* summary);
  // (J^T J + lambda / s^2) h = -g: additive lambda in the scaled variables.
  Status SolveDamped(double lambda, Eigen::VectorXd* h, Summary* summary);
  // L(0) - L(h) = -(2 g.h + |J h|^2): the exact model reduction.
  double PredictedReduction(const Eigen::VectorXd& h) const;
  // x [+] h for every free variable, written into `out` (a full parameter snapshot).
  void Retract(const Eigen::VectorXd& h, std::vector<double>* out) const;
  double ObjectiveAt(const std::vector<double>& parameters, Summary* summary) const;
  void Commit(const std::vector<double>& parameters) { problem_->set_parameters(parameters); }
  // Commits and relinearizes at a point whose objective is known.
  Status CommitAndLinearize(const std::vector<double>& parameters, double objective, Summary* summary) {
    Commit(parameters);
    return Linearize(summary, objective);
  }

  double objective() const { return objective_; }
  const Eigen::VectorXd& gradient() const { return g_; }
  const Eigen::VectorXd& scale() const { return scale_; }
  double ResidualMaxNorm() const;
  // Ceres's relative parameter test per variable block: |h_v| <= eps2 (|x_v| +
  // eps2) for every free v. A whole-vector |x| lets one absurd value (a point
  // 1e200 away) declare every other block converged.
  bool StepWithinRelativeTolerance(const Eigen::VectorXd& h, double eps2) const;
  const BlockJacobian& jacobian() const { return jacobian_; }
  // Warnings about under-determined structure (points seen by < 2 cameras, ...).
  std::vector<std::string> StructureWarnings() const;

 private:
  Problem* problem_;
  BatchSettings settings_;
  ParameterLayout layout_;
  BlockJacobian jacobian_;
  std::unique_ptr<LinearSolver> solver_;
  Eigen::VectorXd g_, diag_, scale_;
  double objective_ = 0.0;
};

}  // namespace rise::internal

#endif  // RISE_SRC_SOLVE_BATCH_ENGINE_H_
