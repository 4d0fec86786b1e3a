// SPDX-License-Identifier: BSD-3-Clause
#include "rise/solve/covariance.h"

#include <algorithm>
#include <sstream>
#include <string>

#include <Eigen/Eigenvalues>
#include <Eigen/SparseCore>

#include "rise/core/timer.h"
#include "rise/linear/block_jacobian.h"
#include "rise/linear/marginals.h"

namespace rise {
namespace {

// The upper triangle of J^T J over the layout's columns. A free variable that
// no factor touches gets a unit diagonal: it decouples from the rest, and it
// is never reported (ComputeCovariance refuses it).
Eigen::SparseMatrix<double> InformationUpper(const Problem& problem, const ParameterLayout& layout,
                                             const BlockJacobian& J) {
  std::vector<Eigen::Triplet<double>> entries;
  for (int f = 0; f < J.num_factors(); ++f) {
    if (problem.IsRemoved(f)) continue;
    const int k = J.residual_dim(f);
    for (int s = 0; s < J.num_slots(f); ++s) {
      const int cs = J.slot_col(f, s);
      if (cs < 0) continue;
      const int ds = J.slot_dim(f, s);
      const double* as = J.slot_block(f, s);
      for (int t = 0; t < J.num_slots(f); ++t) {
        const int ct = J.slot_col(f, t);
        if (ct < cs) continue;  // the pair is taken from its upper side.
        const int dt = J.slot_dim(f, t);
        const double* at = J.slot_block(f, t);
        for (int a = 0; a < ds; ++a) {
          for (int b = 0; b < dt; ++b) {
            if (ct == cs && b < a) continue;
            double sum = 0.0;
            for (int r = 0; r < k; ++r) sum += as[r * ds + a] * at[r * dt + b];
            entries.emplace_back(cs + a, ct + b, sum);
          }
        }
      }
    }
  }
  for (int v : layout.reduced) {
    if (!problem.factors_of(v).empty()) continue;
    for (int a = 0; a < problem.dim(v); ++a) entries.emplace_back(layout.offset[v] + a, layout.offset[v] + a, 1.0);
  }
  Eigen::SparseMatrix<double> H(layout.num_params, layout.num_params);
  H.setFromTriplets(entries.begin(), entries.end());
  H.makeCompressed();
  return H;
}

int VariableAtColumn(const ParameterLayout& layout, const Problem& problem, int column) {
  for (int v : layout.reduced) {
    if (column >= layout.offset[v] && column < layout.offset[v] + problem.dim(v)) return v;
  }
  return -1;
}

}  // namespace

std::vector<int> CovarianceVariables(const Problem& problem) {
  std::vector<int> out;
  for (int v = 0; v < problem.num_variables(); ++v) {
    if (!problem.IsConstant(v) && !problem.factors_of(v).empty()) out.push_back(v);
  }
  return out;
}

Result<Covariance> ComputeCovariance(const Problem& problem,
                                     const std::vector<int>& variables,
                                     const CovarianceOptions& options) {
  const Timer timer;
  if (!(options.min_reciprocal_condition >= 0.0 && options.min_reciprocal_condition < 1.0)) {
    std::ostringstream os;
    os << "CovarianceOptions::min_reciprocal_condition = " << options.min_reciprocal_condition
       << ": must be in [0, 1)";
    return Status::InvalidArgument(os.str());
  }
  if (options.num_threads < 1) {
    return Status::InvalidArgument("CovarianceOptions::num_threads = " + std::to_string(options.num_threads) +
                                   ": must be at least 1");
  }
  Covariance out;
  out.gauge = options.gauge == CovarianceGauge::kConstantVariables ? "constant variables" : "minimum norm";
  out.variables = variables.empty() ? CovarianceVariables(problem) : variables;
  for (int v : out.variables) {
    if (v < 0 || v >= problem.num_variables()) {
      return Status::InvalidArgument("covariance of variable " + std::to_string(v) + ": the problem has " +
                                     std::to_string(problem.num_variables()) + " variables");
    }
    if (problem.IsConstant(v)) {
      return Status::InvalidArgument("covariance of " + problem.VariableName(v) +
                                     ": it is held constant (its covariance is zero by the gauge)");
    }
    if (problem.factors_of(v).empty()) {
      return Status::InvalidArgument("covariance of " + problem.VariableName(v) + ": no factor constrains it");
    }
  }
  const ParameterLayout layout = MakeParameterLayout(problem, /*eliminate_points=*/false);
  out.num_parameters = layout.num_params;
  BlockJacobian J(problem, layout);
  if (Status s = J.Evaluate(problem, options.num_threads, Robustification::kIrls); !s.ok()) {
    return Status::Numerical("covariance: " + s.message());
  }
  const Eigen::SparseMatrix<double> H = InformationUpper(problem, layout, J);

  if (options.gauge == CovarianceGauge::kMinimumNorm) {
    if (layout.num_params > options.max_dense_parameters) {
      return Status::InvalidArgument("covariance in the minimum-norm gauge is dense: the problem has " +
                                     std::to_string(layout.num_params) + " free parameters, above " +
                                     "CovarianceOptions::max_dense_parameters = " +
                                     std::to_string(options.max_dense_parameters) +
                                     "; hold variables constant to fix the gauge instead");
    }
    const Eigen::SparseMatrix<double> full = H.selfadjointView<Eigen::Upper>();
    const Eigen::MatrixXd dense(full);
    const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(dense);
    if (eig.info() != Eigen::Success) return Status::Numerical("covariance: the eigendecomposition did not converge");
    const Eigen::VectorXd& lambda = eig.eigenvalues();
    const double largest = lambda.size() > 0 ? lambda.maxCoeff() : 0.0;
    Eigen::VectorXd inverse = Eigen::VectorXd::Zero(lambda.size());
    for (Eigen::Index i = 0; i < lambda.size(); ++i) {
      if (lambda[i] > options.min_reciprocal_condition * largest && lambda[i] > 0.0) inverse[i] = 1.0 / lambda[i];
    }
    const Eigen::MatrixXd& V = eig.eigenvectors();
    for (int v : out.variables) {
      const int o = layout.offset[v];
      const int d = problem.dim(v);
      const Eigen::MatrixXd Vv = V.middleRows(o, d);
      out.blocks.push_back(Vv * inverse.asDiagonal() * Vv.transpose());
    }
    out.time_s = timer.ElapsedSeconds();
    return out;
  }

  std::vector<int> block_start;
  for (int v : layout.reduced) block_start.push_back(layout.offset[v]);
  block_start.push_back(layout.num_params);
  std::vector<int> wanted;
  for (int v : out.variables) wanted.push_back(layout.reduced_index[v]);
  MarginalBlocksOptions mo;
  mo.min_pivot_ratio = options.min_reciprocal_condition;
  int failed_column = -1;
  Result<MarginalBlocks> blocks = ComputeMarginalBlocks(H, block_start, wanted, mo, &failed_column);
  if (!blocks.ok()) {
    const int v = failed_column >= 0 ? VariableAtColumn(layout, problem, failed_column) : -1;
    return Status::Numerical(
        "covariance: " + blocks.status().message() + (v >= 0 ? " in " + problem.VariableName(v) : std::string()) +
        ". The gauge is free or a variable is unobservable: hold variables constant (BA: two cameras, for its "
        "7-DoF similarity; a pose graph: pose 0), or ask for the minimum-norm gauge");
  }
  out.blocks = std::move(blocks->blocks);
  out.factor_nonzeros = blocks->factor_nonzeros;
  out.time_s = timer.ElapsedSeconds();
  return out;
}

}  // namespace rise
