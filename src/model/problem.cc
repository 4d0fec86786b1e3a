// SPDX-License-Identifier: BSD-3-Clause
#include "rise/model/problem.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "rise/core/check.h"
#include "rise/core/parallel.h"
#include "rise/core/so3.h"

namespace rise {

int Problem::AddVariable(Manifold manifold, VariableRole role, const double* values, int dim) {
  RISE_CHECK(dim > 0) << "dim " << dim;
  RISE_CHECK(manifold != Manifold::kBalCamera || dim == 9) << "BAL camera needs 9 parameters, got " << dim;
  RISE_CHECK(manifold != Manifold::kSe3 || dim == 6) << "SE(3) pose needs 6 parameters, got " << dim;
  Variable v;
  v.manifold = manifold;
  v.role = role;
  v.dim = dim;
  v.offset = static_cast<int>(parameters_.size());
  v.role_index = role_counts_[static_cast<int>(role)]++;
  parameters_.insert(parameters_.end(), values, values + dim);
  variables_.push_back(std::move(v));
  return num_variables() - 1;
}

int Problem::AddFactor(std::unique_ptr<Factor> factor, const RobustKernel& kernel) {
  RISE_CHECK(factor != nullptr);
  const int id = num_factors();
  for (int v : factor->variables()) {
    RISE_CHECK(v >= 0 && v < num_variables()) << "factor " << id << " touches unknown variable " << v;
    variables_[v].factors.push_back(id);
  }
  factor_variables_.insert(factor_variables_.end(), factor->variables().begin(), factor->variables().end());
  factor_variables_start_.push_back(static_cast<int>(factor_variables_.size()));
  factors_.push_back({std::move(factor), kernel});
  return id;
}

void Problem::RemoveFactor(int i) {
  RISE_CHECK(i >= 0 && i < num_factors()) << "factor " << i << " of " << num_factors();
  FactorEntry& entry = factors_[i];
  if (entry.removed) return;
  entry.removed = true;
  ++num_removed_;
  for (int v : entry.factor->variables()) {
    std::vector<int>& list = variables_[v].factors;
    list.erase(std::remove(list.begin(), list.end(), i), list.end());
    ++variables_[v].removed_factors;
  }
}

void Problem::SetConstant(int variable, bool constant) {
  RISE_CHECK(variable >= 0 && variable < num_variables()) << variable;
  variables_[variable].constant = constant;
}

const char* VariableRoleName(VariableRole role) {
  switch (role) {
    case VariableRole::kCamera: return "camera";
    case VariableRole::kPoint: return "point";
    case VariableRole::kPose: return "pose";
    case VariableRole::kOther: return "other";
    case VariableRole::kIntrinsics: return "intrinsics";
  }
  return "other";
}

std::string Problem::VariableName(int variable) const {
  const Variable& v = variables_[variable];
  // "variable 3" reads better in a message than "other 3".
  const char* name = v.role == VariableRole::kOther ? "variable" : VariableRoleName(v.role);
  return std::string(name) + " " + std::to_string(v.role_index);
}

std::string Problem::FactorDescription(int factor) const {
  std::string s = "factor " + std::to_string(factor) + " (";
  const std::vector<int>& vars = factors_[factor].factor->variables();
  for (size_t k = 0; k < vars.size(); ++k) s += (k ? ", " : "") + VariableName(vars[k]);
  return s + ")";
}

void Problem::set_parameters(const std::vector<double>& p) {
  RISE_CHECK(p.size() == parameters_.size()) << p.size() << " vs " << parameters_.size();
  parameters_ = p;
}

void Problem::Plus(Manifold manifold, int dim, const double* x, const double* delta, double* out) {
  switch (manifold) {
    case Manifold::kEuclidean:
      for (int i = 0; i < dim; ++i) out[i] = x[i] + delta[i];
      return;
    case Manifold::kBalCamera: {
      const Eigen::Vector3d w = LeftPlus(Eigen::Map<const Eigen::Vector3d>(x), Eigen::Map<const Eigen::Vector3d>(delta));
      for (int i = 3; i < 9; ++i) out[i] = x[i] + delta[i];
      out[0] = w.x(), out[1] = w.y(), out[2] = w.z();
      return;
    }
    case Manifold::kSe3: {
      // (R, t) <- Exp(dw, dt) * (R, t): R' = Exp(dw) R, t' = Exp(dw) t + J_l(dw) dt.
      const Eigen::Map<const Eigen::Vector3d> dw(delta), dt(delta + 3);
      const Eigen::Vector3d t = Eigen::Map<const Eigen::Vector3d>(x + 3);
      const Eigen::Vector3d w = LeftPlus(Eigen::Map<const Eigen::Vector3d>(x), dw);
      const Eigen::Vector3d t_new = AngleAxisToRotationMatrix(dw) * t + LeftJacobian(dw) * dt;
      for (int i = 0; i < 3; ++i) out[i] = w[i], out[3 + i] = t_new[i];
      return;
    }
  }
}

bool Problem::Linearize(int i,
                        double* residual,
                        double* const* jacobians,
                        const double* parameters,
                        Robustification how,
                        double* objective) const {
  const FactorEntry& entry = factors_[i];
  const Factor& f = *entry.factor;
  const std::vector<int>& vars = f.variables();
  const int n = static_cast<int>(vars.size());
  if (entry.removed) {
    // Zero rows: every J^T J, J^T r and Schur complement built from them
    // is the one of a problem that never had the factor.
    const int k = f.residual_dim();
    std::fill_n(residual, k, 0.0);
    if (objective != nullptr) *objective = 0.0;
    for (int j = 0; jacobians != nullptr && j < n; ++j) {
      if (jacobians[j] != nullptr && !variables_[vars[j]].constant) {
        std::fill_n(jacobians[j], static_cast<size_t>(k) * variables_[vars[j]].dim, 0.0);
      }
    }
    return true;
  }
  const double* base = parameters != nullptr ? parameters : parameters_.data();
  // Small fixed buffers cover every factor in rise; larger arities fall back to the heap.
  constexpr int kInline = 8;
  const double* values_inline[kInline];
  double* jac_inline[kInline];
  int cols_inline[kInline];
  std::vector<const double*> values_heap;
  std::vector<double*> jac_heap;
  std::vector<int> cols_heap;
  const double** values = values_inline;
  double** jac = jac_inline;
  int* cols = cols_inline;
  if (n > kInline) {
    values_heap.resize(n), jac_heap.resize(n), cols_heap.resize(n);
    values = values_heap.data(), jac = jac_heap.data(), cols = cols_heap.data();
  }
  for (int j = 0; j < n; ++j) {
    const Variable& v = variables_[vars[j]];
    values[j] = base + v.offset;
    jac[j] = (jacobians != nullptr && !v.constant) ? jacobians[j] : nullptr;
    cols[j] = v.dim;
  }
  if (!f.Evaluate(values, residual, jacobians != nullptr ? jac : nullptr)) return false;
  const int k = f.residual_dim();
  // The squared norm, not just each entry, must be finite: the kernels see s = |r|^2.
  double s = 0.0;
  for (int r = 0; r < k; ++r) s += residual[r] * residual[r];
  if (!std::isfinite(s)) return false;
  if (jacobians != nullptr) {
    // A NaN in J would reach R or J^T J and surface as a "singular" system,
    // far from the factor that produced it.
    for (int j = 0; j < n; ++j) {
      if (jac[j] == nullptr) continue;
      for (int e = 0; e < k * cols[j]; ++e) {
        if (!std::isfinite(jac[j][e])) return false;
      }
    }
  }
  if (objective != nullptr) {
    const double c = entry.kernel.ObjectiveOf(k, residual);
    *objective = std::isfinite(c) ? c : std::numeric_limits<double>::infinity();
  }
  entry.kernel.Robustify(k, residual, n, jacobians != nullptr ? jac : nullptr, cols, how);
  return true;
}

double Problem::FactorObjective(int i, const double* parameters) const {
  const FactorEntry& entry = factors_[i];
  if (entry.removed) return 0.0;
  const Factor& f = *entry.factor;
  const double* base = parameters != nullptr ? parameters : parameters_.data();
  constexpr int kInline = 8, kInlineResidual = 16;
  const double* values_inline[kInline];
  double r_inline[kInlineResidual];
  std::vector<const double*> values_heap;
  std::vector<double> r_heap;
  const int n = static_cast<int>(f.variables().size());
  const double** values = values_inline;
  if (n > kInline) values_heap.resize(n), values = values_heap.data();
  double* r = r_inline;
  if (f.residual_dim() > kInlineResidual) r_heap.resize(f.residual_dim()), r = r_heap.data();
  for (int j = 0; j < n; ++j) values[j] = base + variables_[f.variables()[j]].offset;
  if (!f.Evaluate(values, r, nullptr)) return std::numeric_limits<double>::infinity();
  const double c = entry.kernel.ObjectiveOf(f.residual_dim(), r);
  return std::isfinite(c) ? c : std::numeric_limits<double>::infinity();
}

double Problem::Objective(int num_threads, const double* parameters) const {
  const int m = num_factors();
  const int chunks = NumChunks(m, num_threads);
  std::vector<double> partial(chunks, 0.0);
  ParallelFor(m, num_threads, [&](int begin, int end, int thread) {
    double sum = 0.0;
    for (int i = begin; i < end && std::isfinite(sum); ++i) sum += FactorObjective(i, parameters);
    partial[thread] = sum;
  });
  double total = 0.0;
  for (double p : partial) total += p;
  return total;
}

}  // namespace rise
