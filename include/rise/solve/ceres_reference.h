// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_SOLVE_CERES_REFERENCE_H_
#define RISE_SOLVE_CERES_REFERENCE_H_

#include <vector>

#include <Eigen/Core>

#include "rise/core/status.h"
#include "rise/model/problem.h"
#include "rise/solve/batch_solvers.h"
#include "rise/solve/summary.h"

namespace rise {

// The same Problem handed to Ceres: each factor's whitened residual and
// analytic tangent Jacobian, each variable's update rule as a ceres::Manifold,
// and each robust kernel as Ceres's own loss (SoftLOneLoss(b) = pseudo-Huber,
// HuberLoss, CauchyLoss). Points are eliminated first (SPARSE_SCHUR).
struct CeresReferenceOptions {
  enum class Method { kLevenbergMarquardt, kDogLeg };  // kDogLeg = Ceres's TRADITIONAL_DOGLEG.
  Method method = Method::kLevenbergMarquardt;
  StoppingCriteria stop;  // mapped onto Ceres's tolerances (same defaults as rise).
  int num_threads = 1;
  IterationCallback callback;
};

// Runs Ceres and fills the same Summary as rise's solvers.
Summary SolveWithCeres(const CeresReferenceOptions& options, Problem* problem);

// ceres::Covariance of the same Problem at its current estimate (SPARSE_QR;
// DENSE_SVD with the null space dropped when minimum_norm): per variable,
// its tangent-space block. The reference rise's ComputeCovariance is checked
// and timed against.
Result<std::vector<Eigen::MatrixXd>> CovarianceWithCeres(const Problem& problem,
                                                         const std::vector<int>& variables,
                                                         bool minimum_norm,
                                                         int num_threads = 1);

}  // namespace rise

#endif  // RISE_SOLVE_CERES_REFERENCE_H_
