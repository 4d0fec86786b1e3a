// SPDX-License-Identifier: BSD-3-Clause
#include "rise/solve/refine_alone.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Dense>

#include "rise/core/check.h"

namespace rise {
namespace {
constexpr int SchurMaxDim = 16;  // ProposeMove's variables: points (3), small Euclidean blocks.
}  // namespace

double VariableObjective(const Problem& problem, int variable, const double* parameters,
                         const std::vector<int>* factors) {
  double s = 0.0;
  for (int f : factors != nullptr ? *factors : problem.factors_of(variable)) s += problem.FactorObjective(f, parameters);
  return s;
}

namespace {

// Block and Column: bounded stack storage for the usual small variables
// (re-triangulation refines thousands of points per update: no allocation
// per point or iteration), heap storage beyond SchurMaxDim.
template <typename Block, typename Column>
double RefineAlone(const Problem& problem, int variable, double objective, std::vector<double>* parameters,
                   const std::vector<int>* factors, const RefineAloneOptions& options) {
  const double tolerance = options.function_tolerance;
  const std::vector<int>& fs = factors != nullptr ? *factors : problem.factors_of(variable);
  const int dim = problem.dim(variable), off = problem.parameter_offset(variable);
  double* x = parameters->data() + off;
  double lambda = 1e-4;
  thread_local std::vector<double> r, J;
  thread_local std::vector<double*> jac;
  for (int it = 0; it < 20; ++it) {
    Block H = Block::Zero(dim, dim);
    Column g = Column::Zero(dim);
    for (int f : fs) {
      const Factor& factor = problem.factor(f);
      const int k = factor.residual_dim();
      r.resize(k);
      J.resize(static_cast<size_t>(k) * dim);
      jac.assign(factor.variables().size(), nullptr);
      for (size_t j = 0; j < factor.variables().size(); ++j) {
        if (factor.variables()[j] == variable) jac[j] = J.data();
      }
      if (!problem.Linearize(f, r.data(), jac.data(), parameters->data(), options.robustification)) {
        return objective;
      }
      // By hand: blocks of 2 x 9 or 2 x 3 are far below what a general
      // matrix product pays for its setup.
      for (int row = 0; row < k; ++row) {
        const double* Jr = J.data() + static_cast<size_t>(row) * dim;
        for (int a = 0; a < dim; ++a) {
          g[a] += Jr[a] * r[row];
          for (int b = 0; b <= a; ++b) H(a, b) += Jr[a] * Jr[b];
        }
      }
    }
    for (int a = 0; a < dim; ++a) {
      for (int b = a + 1; b < dim; ++b) H(a, b) = H(b, a);
    }
    bool improved = false;
    while (!improved && lambda < 1e12) {
      Block D = H;
      D.diagonal() *= 1.0 + lambda;
      const Column delta = D.ldlt().solve(-g);
      if (!delta.allFinite()) break;
      // At convergence the trial only measures rounding, and a rejection
      // would raise lambda through twenty more evaluations of the factors:
      // stop once the model itself promises no measurable gain.
      const double predicted = -(2.0 * g.dot(delta) + delta.dot(H * delta));
      if (!(predicted > tolerance * objective)) return objective;
      const Column old = Eigen::Map<const Column>(x, dim);
      Problem::Plus(problem.manifold(variable), dim, old.data(), delta.data(), x);
      const double trial = VariableObjective(problem, variable, parameters->data(), factors);
      if (trial < objective) {
        improved = true;
        const bool tiny = objective - trial <= tolerance * objective;
        objective = trial;
        lambda = std::max(lambda / 10.0, 1e-12);
        if (tiny) return objective;
      } else {
        Eigen::Map<Column>(x, dim) = old;
        lambda *= 10.0;
      }
    }
    if (!improved) break;
  }
  return objective;
}

}  // namespace

double RefineVariableAlone(const Problem& problem, int variable, double objective, std::vector<double>* parameters,
                           const std::vector<int>* factors, const RefineAloneOptions& options) {
  if (problem.dim(variable) <= SchurMaxDim) {
    using Block = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, SchurMaxDim, SchurMaxDim>;
    using Column = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, SchurMaxDim, 1>;
    return RefineAlone<Block, Column>(problem, variable, objective, parameters, factors, options);
  }
  return RefineAlone<Eigen::MatrixXd, Eigen::VectorXd>(problem, variable, objective, parameters, factors, options);
}

bool ProposeMove(const Problem& problem, int variable, const double* X, std::vector<double>* parameters,
                 double min_gain, bool refine, const RefineAloneOptions& options) {
  const int dim = problem.dim(variable), off = problem.parameter_offset(variable);
  double* x = parameters->data() + off;
  double before[SchurMaxDim];
  RISE_CHECK(dim <= SchurMaxDim) << problem.VariableName(variable);
  std::copy_n(x, dim, before);
  const double current = VariableObjective(problem, variable, parameters->data());
  const double target = std::isfinite(current) ? current * (1.0 - min_gain) : current;
  std::copy_n(X, dim, x);
  double candidate = VariableObjective(problem, variable, parameters->data());
  // Refining costs an LM run: only where the linear solution already gains
  // half of what is asked (a rescue gains nearly all of its objective).
  const double promising = std::isfinite(current) ? current * (1.0 - 0.5 * min_gain) : current;
  if (refine && (candidate < promising || (!std::isfinite(current) && std::isfinite(candidate)))) {
    candidate = RefineVariableAlone(problem, variable, candidate, parameters, nullptr, options);
  }
  if (candidate < target || (candidate < current && !std::isfinite(current))) return true;
  std::copy_n(before, dim, x);
  return false;
}

bool MoveIfBetter(IncrementalSolver* solver, int variable, const double* X, std::vector<double>* parameters,
                  double min_gain) {
  if (!ProposeMove(solver->problem(), variable, X, parameters, min_gain)) return false;
  solver->SetValues(variable, parameters->data() + solver->problem().parameter_offset(variable));
  return true;
}

}  // namespace rise
