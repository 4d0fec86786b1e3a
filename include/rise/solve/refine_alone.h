// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_SOLVE_REFINE_ALONE_H_
#define RISE_SOLVE_REFINE_ALONE_H_

#include <vector>

#include "rise/model/problem.h"
#include "rise/model/robust_kernel.h"
#include "rise/solve/incremental.h"

namespace rise {

// Sum of C over `factors` (null: every factor of `variable`) at `parameters` (a full snapshot).
double VariableObjective(const Problem& problem, int variable, const double* parameters,
                         const std::vector<int>* factors = nullptr);

// How RefineVariableAlone iterates.
struct RefineAloneOptions {
  // It stops once an iteration gains, or its model promises, less than this
  // fraction of the objective (Ceres' function_tolerance; the default
  // converges to rounding, a starting value needs far less).
  double function_tolerance = 1e-12;
  // The robust kernels' linear model. kIrls's is a descent model everywhere,
  // where sqrt(rho)'s overpromises far from the minimum: registering a late
  // ladybug-73 camera at 1e-6 took 12-20 iterations that way and fewer
  // this one (docs/benchmarks.md); it converges linearly, so to rounding it
  // gains nothing.
  Robustification robustification = Robustification::kSqrtCost;
};

// Levenberg-Marquardt on one variable alone (its manifold's update), over
// `factors` (null: all of its factors), everything else held at
// `parameters` (updated in place): re-triangulating a point between solver
// steps, or registering a new camera against the current points.
// `objective` is its VariableObjective at the start; returns the final one
// (never larger).
double RefineVariableAlone(const Problem& problem, int variable, double objective, std::vector<double>* parameters,
                           const std::vector<int>* factors = nullptr,
                           const RefineAloneOptions& options = RefineAloneOptions());

// Moves an estimated Euclidean variable (a point) to X when, refined alone
// from there, its objective beats where it is by more than min_gain of it,
// through SetValues so that the solver's S and next step follow. A rescue
// (a point flung where the robust cost is flat) gains most of its
// objective; min_gain > 0 leaves a point the steps will polish anyway
// where it is. `parameters` is a snapshot of the estimate, left equal to it.
// True when the variable moved.
bool MoveIfBetter(IncrementalSolver* solver, int variable, const double* X, std::vector<double>* parameters,
                  double min_gain = 0.0);

// MoveIfBetter's decision alone: true when X, refined alone (when it already
// gains half of min_gain, and unless !refine: a starting value the solver's
// next step refines anyway), beats the
// variable's objective at `parameters` by more than min_gain of it; its
// slots of `parameters` then hold the new value, else they are unchanged.
// Only those slots are written, so threads may share one snapshot for
// variables that no common factor touches (the points of a BA problem).
bool ProposeMove(const Problem& problem, int variable, const double* X, std::vector<double>* parameters,
                 double min_gain = 0.0, bool refine = true, const RefineAloneOptions& options = RefineAloneOptions());

}  // namespace rise

#endif  // RISE_SOLVE_REFINE_ALONE_H_
