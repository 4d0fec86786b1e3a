// SPDX-License-Identifier: BSD-3-Clause
// CovarianceWithCeres, apart from SolveWithCeres (see ceres_problem.h).
#include <algorithm>
#include <string>
#include <utility>
#include <vector>

#include <ceres/ceres.h>
#include <glog/logging.h>

#include "ceres_problem.h"
#include "rise/solve/ceres_reference.h"

namespace rise {

using internal::BuildCeresProblem;

Result<std::vector<Eigen::MatrixXd>> CovarianceWithCeres(const Problem& problem,
                                                         const std::vector<int>& variables,
                                                         bool minimum_norm,
                                                         int num_threads) {
  std::vector<double> params = problem.parameters();
  ceres::Problem::Options problem_options;
  problem_options.manifold_ownership = ceres::TAKE_OWNERSHIP;
  ceres::Problem ceres_problem(problem_options);
  BuildCeresProblem(problem, &params, &ceres_problem);
  ceres::Covariance::Options co;
  co.algorithm_type = minimum_norm ? ceres::DENSE_SVD : ceres::SPARSE_QR;
  if (minimum_norm) co.null_space_rank = -1;
  co.num_threads = num_threads;
  ceres::Covariance covariance(co);
  std::vector<std::pair<const double*, const double*>> pairs;
  for (int v : variables) {
    if (v < 0 || v >= problem.num_variables() || problem.IsConstant(v) || problem.factors_of(v).empty()) {
      return Status::InvalidArgument("Ceres covariance of variable " + std::to_string(v) +
                                     ": not a free variable with a factor");
    }
    const double* b = params.data() + problem.parameter_offset(v);
    pairs.emplace_back(b, b);
  }
  const int saved_minloglevel = FLAGS_minloglevel;
  FLAGS_minloglevel = std::max(saved_minloglevel, 2);
  const bool computed = covariance.Compute(pairs, &ceres_problem);
  FLAGS_minloglevel = saved_minloglevel;
  if (!computed) return Status::Numerical("ceres::Covariance::Compute failed (rank-deficient or undefined Jacobian)");
  std::vector<Eigen::MatrixXd> blocks;
  for (int v : variables) {
    const int d = problem.dim(v);
    Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> c(d, d);
    const double* b = params.data() + problem.parameter_offset(v);
    if (!covariance.GetCovarianceBlockInTangentSpace(b, b, c.data())) {
      return Status::Numerical("ceres::Covariance has no block for " + problem.VariableName(v));
    }
    blocks.emplace_back(c);
  }
  return blocks;
}

}  // namespace rise
