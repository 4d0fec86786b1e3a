// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_SRC_SOLVE_INCREMENTAL_STATE_H_
#define RISE_SRC_SOLVE_INCREMENTAL_STATE_H_

// IncrementalSolver's private state, shared by its phases (incremental.cc:
// columns, folds, relinearization; incremental_step.cc: the step;
// incremental_proposal.cc: proposal, acceptance, record) and its batch
// refinement (incremental_refine.cc).
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "incremental_system.h"
#include "rise/solve/incremental.h"

namespace rise {
namespace internal {

// Where RISE and iSAM differ (paper Sec. V); everything else is one loop.
struct MethodPolicy {
  bool dog_leg;            // RISE: the dog-leg step within Delta (Alg. 1); iSAM: h = h_gn.
  bool reject;             // RISE: keep the estimate unless rho > 0 (Alg. 4, line 20); iSAM takes every finite step.
  bool tolerate_singular;  // RISE: damp a singular system, or take the Cauchy point; iSAM: early termination.
};

inline MethodPolicy PolicyOf(IncrementalMethod method) {
  if (method == IncrementalMethod::kRise) return {true, true, true};
  return {false, false, false};
}

// A variable's place in the Schur-structured factor (State::schur_kind).
constexpr char kNotInSchur = 0, kSchurRoot = 1, kSchurPoint = 2;

}  // namespace internal

// One update's step and what it led to.
struct IncrementalSolver::Proposal {
  Eigen::VectorXd h;         // the dog-leg (or GN) step from x_lin, unscaled.
  Eigen::VectorXd q, h_gn, Rq;  // ComputeStep's s.*s.*g, R^-1 d and R q.
  Eigen::VectorXd Rh;           // R h, from d and R q without another pass over R.
  Eigen::VectorXd h_taken;   // the step the proposal takes (h where a variable moved, delta elsewhere).
  bool taken_where_moved = false;  // h_taken differs from delta at moved variables alone (wildfire).
  Eigen::VectorXd scale;
  std::vector<double> scale_column_sq;  // |R e_i|^2 that scale was computed from.
  Eigen::VectorXd tolerance;  // kRowSparse: per column, the partial back-substitution's.
  double predicted = 0.0;    // L(0) - L(h_taken), exactly.
  std::vector<double> proposed;  // the proposed estimate.
  std::vector<char> moved;       // per variable.
  std::vector<int> moved_variables;  // the variables with moved[v], in the order they were found.
  std::vector<int> evaluate;     // the factors evaluated there (the others keep S_f at the estimate).
  std::vector<double> trial;     // S_f at the proposal, per factor of `evaluate`.
  double objective = 0.0;        // S at the proposal.
  double actual = 0.0;           // S(x_lin) - S(proposal).
  bool finite = true;
  // The step changes no variable beyond rounding, or its model predicts no
  // reduction: rho is noise then, and Delta must not learn from it.
  bool degenerate = false;
  // A local step: its model, per local entry its column, and S at the
  // estimate it starts from (its gain ratio's reference, not S(x_lin)).
  bool local = false;
  SchurSquareRootFactor::LocalModel model;
  std::vector<int> local_columns;
  Eigen::VectorXd local_origin;  // delta on the local columns when the step was computed.
  // A global step from the estimate (local_cameras with global_step_every):
  // b = R^T (d - R delta), R s, and the delta it started from.
  bool from_estimate = false;
  Eigen::VectorXd b, Rs, origin;
  double objective_before = 0.0;
};

// Everything Algorithm 4 caches between updates. Vectors over the tangent
// space are in the system's column order; each free variable owns a
// contiguous range. The estimate is x_lin [+] delta, variable by variable.
struct IncrementalSolver::State {
  std::unique_ptr<internal::IncrementalSystem> system;  // R, d, g (created at the first update).
  std::vector<double> x_lin;      // linearization point: a full parameter snapshot.
  Eigen::VectorXd delta;          // accepted step from x_lin.
  Eigen::VectorXd scale;          // trust-region metric of the last step (1 for columns not seen by one).
  double objective_lin = 0.0;     // S(x_lin) over every incorporated factor.
  std::vector<double> factor_objective_lin;  // S_f at x_lin.
  double radius = 0.0;
  int degenerate_steps = 0;  // updates whose step was at rounding level (Delta kept).
  int radius_floors = 0;     // updates that raised Delta to its floor.
  int known_variables = 0;
  int known_factors = 0;
  int updates = 0;
  // This update's new variables, factors and columns.
  int first_new_variable = 0;
  int first_new_factor = 0;
  int new_columns = 0;
  std::vector<int> factor_arrival;  // per factor: the update it arrived in.
  std::vector<int> recent;          // scratch: the variables a constrained ordering keeps last.
  std::vector<int> variable_stamp;  // per variable: scratch for deduplication (with stamp_value).
  // S per factor at the current estimate; valid[f] false until evaluated there.
  std::vector<double> factor_objective;
  std::vector<char> factor_valid;
  std::vector<char> marked;       // per variable: moved by SetValues; its factors relinearize next.
  bool moved_by_caller = false;   // SetValues under a system that relinearizes only fully.
  bool stale = false;             // RefineInBatch moved everything: relinearize fully next.
  std::vector<int> removed;       // incorporated factors removed since the last update (kSchur refolds them).
  bool model_stale = false;       // the last update's model missed S (relinearize_model_error).
  long long residual_rows = 0;    // sum of the incorporated factors' residual dimensions.
  int robust_factors = 0;         // incorporated factors with a robust kernel.
  std::vector<int> last_moved;    // per variable (IncrementalSolver::last_moved).
  std::vector<int> stamp;         // per factor: scratch for deduplication.
  int stamp_value = 0;
  std::string failure;
  // The last computed step (before wildfire), for internal::IncrementalInspector
  // (its metric is `scale`).
  Eigen::VectorXd last_step;
  double last_step_radius = 0.0;
  internal::StepVectors step_vectors;  // h_gn and R q kept up to date (kRowSparse).
  // This update's local step (PlanLocalStep): the root variables and the
  // points it frees, as problem variables; empty when the step is global.
  std::vector<int> local_roots, local_points;
  bool local_all = false;  // the step from the estimate frees every variable (global_step_every).
  bool stepped_locally = false;  // a local step was accepted since the last full relinearization.
  std::vector<int> shared;  // per variable: scratch counts of shared points.
  std::vector<char> schur_kind;  // per known variable (kSchur): internal::kNotInSchur, kSchurRoot or kSchurPoint.
  // Scratch kept across updates, so that a steady update allocates nothing large.
  internal::LinearizedFactors rows;
  std::vector<int> ids;
  Proposal proposal;
};

}  // namespace rise

#endif  // RISE_SRC_SOLVE_INCREMENTAL_STATE_H_
