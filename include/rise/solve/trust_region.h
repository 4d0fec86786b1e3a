// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_SOLVE_TRUST_REGION_H_
#define RISE_SOLVE_TRUST_REGION_H_

#include <Eigen/Core>

#include "rise/solve/summary.h"

namespace rise {

// Algorithm 1: the dog-leg step inside a ball of radius delta. Vectors are in
// the trust-region metric (scaled variables). beta comes from the
// cancellation-free root of |h_sd + beta (h_gn - h_sd)| = delta, clamped to
// [0, 1]; a zero h_sd or h_gn is handled (no division by zero).
struct DogLegStep {
  Eigen::VectorXd h;
  StepKind kind = StepKind::kNone;
  double beta = 0.0;
};
DogLegStep ComputeDogLegStep(const Eigen::VectorXd& h_gn, const Eigen::VectorXd& h_sd, double delta);

// Algorithm 2: rho > 0.75 -> max(delta, 3 |h|); rho < 0.25 -> delta / 2.
double UpdateTrustRadius(double rho, double step_norm, double delta);

// After a rejected Gauss-Newton step shorter than delta (the region did not
// bound it), every halving that leaves delta >= |h_gn| proposes the same step
// and is rejected the same way: the first halved delta below step_norm,
// where Algorithm 2's halvings would arrive, skipping those evaluations.
// Returns delta unchanged when step_norm is 0 or not finite.
double HalveBelowStep(double delta, double step_norm);

// Gain ratio, eq. (23): actual / predicted reduction of the objective.
// Defined for every input: a non-finite actual reduction gives -infinity
// (reject); a predicted reduction <= 0 gives 0.5 when the objective still
// decreased (accept, keep delta) and -1 otherwise (reject, shrink).
double GainRatio(double actual_reduction, double predicted_reduction);

// Steepest-descent scale, eq. (25): alpha = |g|^2 / |J g|^2, with 0 when g = 0
// and when |J g| = 0 (no curvature information: the caller keeps only GN).
double SteepestDescentScale(double g_squared_norm, double Jg_squared_norm);

}  // namespace rise

#endif  // RISE_SOLVE_TRUST_REGION_H_
