// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_SRC_SOLVE_CERES_PROBLEM_H_
#define RISE_SRC_SOLVE_CERES_PROBLEM_H_

#include <vector>

#include <ceres/ceres.h>

#include "rise/model/problem.h"

namespace rise::internal {

// The rise Problem as a ceres::Problem over `params` (a copy of its
// parameters): each factor's residual and analytic tangent Jacobian, each
// variable's update rule as a ceres::Manifold with an identity PlusJacobian,
// each kernel as Ceres's loss; variables no factor touches are left out, as
// Ceres requires. Shared by SolveWithCeres and CovarianceWithCeres, which
// live in separate files so that a binary solving with Ceres does not link
// Ceres's covariance code (under the sanitizers its Eigen instantiations,
// built without them, would be merged with rise's).
void BuildCeresProblem(const Problem& problem, std::vector<double>* params, ceres::Problem* ceres_problem);

}  // namespace rise::internal

#endif  // RISE_SRC_SOLVE_CERES_PROBLEM_H_
