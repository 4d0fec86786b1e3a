// SPDX-License-Identifier: BSD-3-Clause
#include "rise/solve/refine_alone.h"

#include <algorithm>

#include <Eigen/Dense>

#include "rise/core/check.h"

namespace rise {

double VariableObjective(const Problem& problem, int variable, const double* parameters) {
  double s = 0.0;
  for (int f : problem.factors_of(variable)) s += problem.FactorObjective(f, parameters);
  return s;
}

double RefineVariableAlone(const Problem& problem, int variable, double objective, std::vector<double>* parameters) {
  RISE_CHECK(problem.manifold(variable) == Manifold::kEuclidean) << "RefineVariableAlone: " << problem.VariableName(variable);
  const int dim = problem.dim(variable), off = problem.parameter_offset(variable);
  double* x = parameters->data() + off;
  double lambda = 1e-4;
  std::vector<double> r, J;
  std::vector<double*> jac;
  for (int it = 0; it < 20; ++it) {
    Eigen::MatrixXd H = Eigen::MatrixXd::Zero(dim, dim);
    Eigen::VectorXd g = Eigen::VectorXd::Zero(dim);
    for (int f : problem.factors_of(variable)) {
      const Factor& factor = problem.factor(f);
      const int k = factor.residual_dim();
      r.resize(k);
      J.resize(static_cast<size_t>(k) * dim);
      jac.assign(factor.variables().size(), nullptr);
      for (size_t j = 0; j < factor.variables().size(); ++j) {
        if (factor.variables()[j] == variable) jac[j] = J.data();
      }
      if (!problem.Linearize(f, r.data(), jac.data(), parameters->data())) return objective;
      const Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> Jm(J.data(), k, dim);
      const Eigen::Map<const Eigen::VectorXd> rm(r.data(), k);
      H.noalias() += Jm.transpose() * Jm;
      g.noalias() += Jm.transpose() * rm;
    }
    bool improved = false;
    while (!improved && lambda < 1e12) {
      Eigen::MatrixXd D = H;
      D.diagonal() *= 1.0 + lambda;
      const Eigen::VectorXd delta = D.ldlt().solve(-g);
      if (!delta.allFinite()) break;
      const Eigen::VectorXd old = Eigen::Map<const Eigen::VectorXd>(x, dim);
      Eigen::Map<Eigen::VectorXd>(x, dim) = old + delta;
      const double trial = VariableObjective(problem, variable, parameters->data());
      if (trial < objective) {
        improved = true;
        const bool tiny = objective - trial <= 1e-12 * objective;
        objective = trial;
        lambda = std::max(lambda / 10.0, 1e-12);
        if (tiny) return objective;
      } else {
        Eigen::Map<Eigen::VectorXd>(x, dim) = old;
        lambda *= 10.0;
      }
    }
    if (!improved) break;
  }
  return objective;
}

bool MoveIfBetter(IncrementalSolver* solver, int variable, const double* X, std::vector<double>* parameters) {
  const Problem& problem = solver->problem();
  const int dim = problem.dim(variable), off = problem.parameter_offset(variable);
  double* x = parameters->data() + off;
  const double current = VariableObjective(problem, variable, parameters->data());
  std::copy_n(X, dim, x);
  double candidate = VariableObjective(problem, variable, parameters->data());
  if (candidate < current) candidate = RefineVariableAlone(problem, variable, candidate, parameters);
  if (candidate < current) {
    solver->SetValues(variable, x);
    return true;
  }
  std::copy_n(problem.values(variable), dim, x);
  return false;
}

}  // namespace rise
