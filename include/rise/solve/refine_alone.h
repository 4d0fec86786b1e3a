// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_SOLVE_REFINE_ALONE_H_
#define RISE_SOLVE_REFINE_ALONE_H_

#include <vector>

#include "rise/model/problem.h"
#include "rise/solve/incremental.h"

namespace rise {

// Sum of C over the factors of `variable` at `parameters` (a full snapshot).
double VariableObjective(const Problem& problem, int variable, const double* parameters);

// Levenberg-Marquardt on one Euclidean variable alone, everything else held
// at `parameters` (updated in place): re-triangulating a point between
// solver steps. `objective` is its VariableObjective at the start; returns
// the final one (never larger).
double RefineVariableAlone(const Problem& problem, int variable, double objective, std::vector<double>* parameters);

// Moves an estimated Euclidean variable (a point) to X when, refined alone
// from there, its objective beats where it is, through SetValues so that the
// solver's S and next step follow. `parameters` is a snapshot of the
// estimate, left equal to it. True when the variable moved.
bool MoveIfBetter(IncrementalSolver* solver, int variable, const double* X, std::vector<double>* parameters);

}  // namespace rise

#endif  // RISE_SOLVE_REFINE_ALONE_H_
