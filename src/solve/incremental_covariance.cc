// SPDX-License-Identifier: BSD-3-Clause
// Marginal covariances of the online solver: from its own row-sparse R where
// that is the current model, else from a fresh factorization at the estimate.
#include <cmath>
#include <string>
#include <utility>
#include <vector>

#include "incremental_state.h"
#include "rise/core/timer.h"
#include "rise/linear/marginals.h"
#include "rise/linear/square_root_factor.h"
#include "rise/solve/incremental.h"

namespace rise {

Result<Covariance> IncrementalSolver::ComputeCovariance(const std::vector<int>& variables,
                                                        const CovarianceOptions& options) const {
  const Timer timer;
  const State& st = *state_;
  std::vector<int> wanted = variables;
  if (wanted.empty()) {
    for (int v : CovarianceVariables(problem_)) {
      if (v < st.known_variables) wanted.push_back(v);
    }
  }
  for (int v : wanted) {
    if (v >= 0 && v < problem_.num_variables() && v >= st.known_variables) {
      return Status::InvalidArgument("covariance of " + problem_.VariableName(v) +
                                     ": it is staged, not yet estimated (call Update first)");
    }
  }
  const auto* R = st.system != nullptr ? dynamic_cast<const SquareRootFactor*>(&st.system->factor()) : nullptr;
  // R is the model only while nothing waits to be refolded into it.
  const bool r_is_current = R != nullptr && !st.stale && !st.moved_by_caller && st.removed.empty() &&
                            options.gauge == CovarianceGauge::kConstantVariables;
  if (!r_is_current) return rise::ComputeCovariance(problem_, wanted, options);

  Covariance out;
  out.gauge = "constant variables";
  out.source = "incremental factor";
  out.variables = wanted;
  out.num_parameters = R->size();
  out.factor_nonzeros = R->nonzeros();
  std::vector<std::pair<int, int>> blocks;
  for (int v : wanted) {
    if (v < 0 || v >= problem_.num_variables() || problem_.IsConstant(v) || problem_.factors_of(v).empty()) {
      return rise::ComputeCovariance(problem_, wanted, options);  // the same refusal, worded once.
    }
    blocks.emplace_back(st.system->column(v), problem_.dim(v));
  }
  // The same rank test as a fresh factorization: pivot^2 against |R e_i|^2.
  const Eigen::SparseMatrix<double> L = R->TransposeToLower();
  const std::vector<double>& column_sq = R->column_squared_norms();
  for (int i = 0; i < R->size(); ++i) {
    const int b = L.outerIndexPtr()[i];
    const bool has_pivot = L.outerIndexPtr()[i + 1] > b && L.innerIndexPtr()[b] == i;
    const double pivot = has_pivot ? L.valuePtr()[b] : 0.0;
    if (!(pivot * pivot >= options.min_reciprocal_condition * column_sq[i]) || pivot == 0.0) {
      std::string who = "column " + std::to_string(i);
      for (int v = 0; v < st.known_variables; ++v) {
        const int c = st.system->column(v);
        if (c >= 0 && i >= c && i < c + problem_.dim(v)) who = problem_.VariableName(v);
      }
      return Status::Numerical("covariance: the solver's factor is rank deficient in " + who +
                               ". The gauge is free or a variable is unobservable: hold variables constant (BA: two "
                               "cameras, for its 7-DoF similarity; a pose graph: pose 0)");
    }
  }
  Result<std::vector<Eigen::MatrixXd>> marginals = MarginalBlocksOfFactor(L, blocks);
  // Givens keeps R's pattern closed; should a dropped entry break that, the
  // estimate's factorization still answers.
  if (!marginals.ok()) return rise::ComputeCovariance(problem_, wanted, options);
  out.blocks = std::move(*marginals);
  out.time_s = timer.ElapsedSeconds();
  return out;
}

}  // namespace rise
