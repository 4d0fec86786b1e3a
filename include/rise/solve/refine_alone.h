// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_SOLVE_REFINE_ALONE_H_
#define RISE_SOLVE_REFINE_ALONE_H_

#include <vector>

#include "rise/model/problem.h"

namespace rise {

// Sum of C over the factors of `variable` at `parameters` (a full snapshot).
double VariableObjective(const Problem& problem, int variable, const double* parameters);

// Levenberg-Marquardt on one Euclidean variable alone, everything else held
// at `parameters` (updated in place): re-triangulating a point between
// solver steps. `objective` is its VariableObjective at the start; returns
// the final one (never larger).
double RefineVariableAlone(const Problem& problem, int variable, double objective, std::vector<double>* parameters);

}  // namespace rise

#endif  // RISE_SOLVE_REFINE_ALONE_H_
