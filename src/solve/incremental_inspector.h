// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_SRC_SOLVE_INCREMENTAL_INSPECTOR_H_
#define RISE_SRC_SOLVE_INCREMENTAL_INSPECTOR_H_

#include <vector>

#include <Eigen/Core>

#include "rise/linear/square_root_factor.h"
#include "rise/solve/incremental.h"

namespace rise::internal {

// Read access to an IncrementalSolver's linear model for invariant tests
// (GTSAM's isam_check): R, d and g at the linearization point, where each
// variable's columns are, the regularization on each column, and the step
// the last update computed (before wildfire) with its metric and Delta.
class IncrementalInspector {
 public:
  explicit IncrementalInspector(const IncrementalSolver& solver) : solver_(solver) {}

  // Factors the root first if a local step left it for later.
  const SquareRootInformation& factor() const;
  const Eigen::VectorXd& gradient() const;  // J^T r at the linearization point.
  const std::vector<double>& linearization_point() const;
  int column(int variable) const;  // -1: constant.
  // diag(R^T R - J^T J): regularization and damping per column; empty when
  // the factor cannot tell (a row-sparse R with regularization rows).
  Eigen::VectorXd Damping() const;
  const Eigen::VectorXd& last_step() const;   // unscaled, from the linearization point.
  const Eigen::VectorXd& last_scale() const;  // the trust-region metric s (h = s .* h~).
  double last_radius() const;                 // Delta the last step was computed for.
  // The h_gn the last step blended, and (kRowSparse) the per-column tolerance
  // of the partial back-substitution that gave it (empty otherwise).
  const Eigen::VectorXd& last_gauss_newton_step() const;
  const Eigen::VectorXd& last_back_substitution_tolerance() const;
  const Eigen::VectorXd& delta() const;       // accepted step: estimate = x_lin [+] delta.
  // The last update's local step (IncrementalOptions::local_cameras): the
  // root variables and points it freed; both empty after a global step.
  // Its last_step() is from x_lin like any other, delta() before it is
  // last_step() off the local columns.
  const std::vector<int>& last_local_roots() const;
  const std::vector<int>& last_local_points() const;
  // The delta the last local step started from (off its columns, its step).
  Eigen::VectorXd last_step_origin() const;
  // The step the last proposal took (after wildfire) and its model reduction
  // (from x_lin, or from last_step_origin() for a step from the estimate).
  const Eigen::VectorXd& last_step_taken() const;
  double last_predicted_reduction() const;

 private:
  const IncrementalSolver& solver_;
};

}  // namespace rise::internal

#endif  // RISE_SRC_SOLVE_INCREMENTAL_INSPECTOR_H_
