// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_MODEL_FACTOR_H_
#define RISE_MODEL_FACTOR_H_

#include <utility>
#include <vector>

namespace rise {

// One summand of the objective: a whitened residual r(x_1, ..., x_k) of fixed
// dimension over the variables it touches. Factors know nothing of robust
// kernels (the Problem applies them) or of solvers.
class Factor {
 public:
  Factor(int residual_dim, std::vector<int> variables)
      : residual_dim_(residual_dim), variables_(std::move(variables)) {}
  virtual ~Factor() = default;
  Factor(const Factor&) = delete;
  Factor& operator=(const Factor&) = delete;

  int residual_dim() const { return residual_dim_; }
  // Problem variable ids, in the order Evaluate's values and jacobians use.
  const std::vector<int>& variables() const { return variables_; }

  // Whitened residual at values[j] (variable j's parameter block) and, for each
  // j with jacobians != nullptr and jacobians[j] != nullptr, the row-major
  // residual_dim x tangent_dim Jacobian with respect to variable j's tangent
  // update (the Problem's Plus). Returns false where the residual is undefined
  // (e.g. a point on the camera plane); outputs are then unspecified.
  virtual bool Evaluate(const double* const* values, double* residual, double* const* jacobians) const = 0;

 private:
  int residual_dim_;
  std::vector<int> variables_;
};

}  // namespace rise

#endif  // RISE_MODEL_FACTOR_H_
