// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_SRC_SOLVE_INCREMENTAL_SYSTEM_H_
#define RISE_SRC_SOLVE_INCREMENTAL_SYSTEM_H_

#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "rise/core/status.h"
#include "rise/linear/schur_square_root_factor.h"
#include "rise/linear/square_root_factor.h"
#include "rise/model/problem.h"
#include "rise/solve/incremental.h"

namespace rise::internal {

// Factors linearized at one point: entry i is factor ids[i], its residual at
// residuals[res_begin[i]], and per variable slot s a row-major k x dim block
// at jacobians[jac_begin[slot_begin[i] + s]] (-1 for a constant variable).
struct LinearizedFactors {
  std::vector<int> ids;
  std::vector<int> res_begin, slot_begin, jac_begin;
  std::vector<double> residuals, jacobians;
  std::vector<double> objective;  // S_f at the point (sum of C).
  int size() const { return static_cast<int>(ids.size()); }
  const double* residual(int i) const { return residuals.data() + res_begin[i]; }
  const double* jacobian(int i, int slot) const {
    const int o = jac_begin[slot_begin[i] + slot];
    return o < 0 ? nullptr : jacobians.data() + o;
  }
};

// Linearizes factors `ids` of `problem` at `x` (a full parameter snapshot) in
// parallel. objective: |r~|^2 for kSqrtCost when objective_from_residual,
// else the kernel's C of the unweighted residual, from the same evaluation.
// Fails naming the first factor whose residual is undefined or not finite
// there.
Status LinearizeFactors(const Problem& problem,
                        const std::vector<int>& ids,
                        const double* x,
                        Robustification how,
                        bool objective_from_residual,
                        int num_threads,
                        LinearizedFactors* out);

// Settings every system takes from IncrementalOptions (and the method).
struct SystemSettings {
  double regularization = 0.0;
  bool damp_on_failure = true;  // RISE; iSAM stops instead.
  double damping_start = 1e-10;
  double damping_max = 1e-2;
  IncrementalOrdering ordering = IncrementalOrdering::kConstrainedColamd;
  int num_threads = 1;
};

// The step's vectors kept between updates where the system can update them
// in place of solving again (IncrementalSystem::UpdateStepVectors).
struct StepVectors {
  Eigen::VectorXd h_gn;        // R^-1 d, up to the back-substitution tolerance.
  Eigen::VectorXd propagated;  // per column: the h_gn last propagated to the rows reading it.
  Eigen::VectorXd q, Rq;       // the q that Rq holds R q for.
  int rows_solved = 0;         // rows back-substituted by the last call.
};

// The linear model of the incremental solver at its linearization point: a
// square-root information factor R, d (rise/linear/square_root_factor.h),
// the gradient g = J^T r, and how new and relinearized factors enter it.
class IncrementalSystem {
 public:
  virtual ~IncrementalSystem() = default;
  virtual const SquareRootInformation& factor() const = 0;
  virtual const Eigen::VectorXd& gradient() const = 0;  // J^T r, column order.
  virtual int size() const = 0;
  virtual int column(int variable) const = 0;  // first column of a variable, -1 when constant.
  // True when Fold can replace factors already in R (fluid relinearization);
  // otherwise only new factors enter between full relinearizations.
  virtual bool fluid() const = 0;
  virtual IncrementalFactorization kind() const = 0;
  // Appends columns for the problem's variables [first, end) (free ones).
  virtual void AddVariables(const Problem& problem, int first, int end) = 0;
  // R and d from scratch from every factor (`all`, in factor id order);
  // `last`: the variables a constrained ordering keeps last (the recent ones).
  virtual Status Rebuild(const Problem& problem,
                         const LinearizedFactors& all,
                         const std::vector<int>& last,
                         UpdateSummary* u) = 0;
  // Folds new factors (ids >= first_new_factor) and, when fluid(), replaced
  // ones into R and d. new_columns: columns appended since the last call.
  virtual Status Fold(const Problem& problem,
                      const LinearizedFactors& rows,
                      int first_new_factor,
                      int new_columns,
                      UpdateSummary* u) = 0;
  virtual void set_regularization(double regularization) = 0;
  // diag(R^T R - J^T J) per column, or empty when unknown (IncrementalInspector).
  virtual Eigen::VectorXd Damping() const = 0;
  // True once the folding work that the aging ordering added since the last
  // Rebuild passes `ratio` times that Rebuild's cost (row-sparse: rotated
  // entries beyond the first folds' mean, against Cholesky flops and
  // assembled nonzeros in the same unit): reordering is cheaper now.
  virtual bool OrderingStale(double ratio) const {
    (void)ratio;
    return false;
  }
  // Brings sv's h_gn (and, with_Rq, R q for the new q) up to date with R and
  // d from where they changed since the last call: partial back-substitution
  // with a tolerance per column (0 everywhere: R^-1 d to rounding). False when
  // the system cannot; the caller then solves in full.
  virtual bool UpdateStepVectors(const Eigen::VectorXd& q, const Eigen::VectorXd& tolerance, bool with_Rq,
                                 StepVectors* sv) {
    (void)q, (void)tolerance, (void)with_Rq, (void)sv;
    return false;
  }
  // Local steps (kSchur): the Schur factor and a problem variable's index in
  // it (-1: constant), or null when the system has none.
  virtual const SchurSquareRootFactor* schur() const { return nullptr; }
  virtual int schur_index(int variable) const {
    (void)variable;
    return -1;
  }
  // The next Fold leaves the root's Cholesky factor for later (a local step
  // reads S itself); factor() is usable again after EnsureFactored.
  virtual void DeferRoot() {}
  virtual Status EnsureFactored(const Problem& problem, UpdateSummary* u) {
    (void)problem, (void)u;
    return Status::Ok();
  }
};

// Row-sparse R with Givens updates (SquareRootFactor): the paper's iSAM.
std::unique_ptr<IncrementalSystem> MakeRowSparseSystem(const SystemSettings& settings);
// Points eliminated first, dense root (SchurSquareRootFactor): bundle adjustment.
std::unique_ptr<IncrementalSystem> MakeSchurSystem(const SystemSettings& settings);

// Variables the Schur system eliminates: free points of at most
// SchurSquareRootFactor::kMaxPointDim columns.
bool IsEliminated(const Problem& problem, int variable);
// kAuto's choice for a problem at its first update: kSchur when it has a
// variable to eliminate and no factor touches two of them.
IncrementalFactorization ChooseFactorization(const Problem& problem, IncrementalFactorization requested);

}  // namespace rise::internal

#endif  // RISE_SRC_SOLVE_INCREMENTAL_SYSTEM_H_
