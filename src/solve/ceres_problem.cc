// SPDX-License-Identifier: BSD-3-Clause
#include "ceres_problem.h"

#include <memory>
#include <vector>

#include "rise/core/so3.h"

namespace rise::internal {
namespace {

// Ceres multiplies a cost's ambient Jacobian by PlusJacobian. rise's factors
// already return Jacobians in the tangent of their own update rule, so the
// manifold reports an identity PlusJacobian and applies rise's Plus: Ceres
// then optimizes exactly the model rise does.
class RiseManifold final : public ceres::Manifold {
 public:
  RiseManifold(rise::Manifold manifold, int dim) : manifold_(manifold), dim_(dim) {}
  int AmbientSize() const override { return dim_; }
  int TangentSize() const override { return dim_; }
  bool Plus(const double* x, const double* delta, double* x_plus_delta) const override {
    Problem::Plus(manifold_, dim_, x, delta, x_plus_delta);
    return true;
  }
  bool PlusJacobian(const double*, double* jacobian) const override {
    Eigen::Map<Eigen::MatrixXd>(jacobian, dim_, dim_).setIdentity();
    return true;
  }
  bool Minus(const double* y, const double* x, double* y_minus_x) const override {
    for (int i = 0; i < dim_; ++i) y_minus_x[i] = y[i] - x[i];
    if (manifold_ != rise::Manifold::kEuclidean) {
      const Eigen::Matrix3d Ry = AngleAxisToRotationMatrix(Eigen::Map<const Eigen::Vector3d>(y));
      const Eigen::Matrix3d Rx = AngleAxisToRotationMatrix(Eigen::Map<const Eigen::Vector3d>(x));
      const Eigen::Vector3d w = RotationMatrixToAngleAxis(Ry * Rx.transpose());
      for (int i = 0; i < 3; ++i) y_minus_x[i] = w[i];
    }
    return true;
  }
  bool MinusJacobian(const double*, double* jacobian) const override {
    Eigen::Map<Eigen::MatrixXd>(jacobian, dim_, dim_).setIdentity();
    return true;
  }

 private:
  rise::Manifold manifold_;
  int dim_;
};

// The raw whitened residual of a rise factor (Ceres applies the loss), or one
// scalar component of it when the kernel is per component.
class FactorCost final : public ceres::CostFunction {
 public:
  FactorCost(const Problem& problem, int factor, int component)
      : factor_(&problem.factor(factor)), component_(component) {
    set_num_residuals(component < 0 ? factor_->residual_dim() : 1);
    for (int v : factor_->variables()) mutable_parameter_block_sizes()->push_back(problem.dim(v));
  }
  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override {
    const int k = factor_->residual_dim();
    if (component_ < 0) return factor_->Evaluate(parameters, residuals, jacobians);
    std::vector<double> r(k);
    const int n = static_cast<int>(factor_->variables().size());
    std::vector<std::vector<double>> J(n);
    std::vector<double*> jp(n, nullptr);
    for (int j = 0; j < n; ++j) {
      if (jacobians != nullptr && jacobians[j] != nullptr) {
        J[j].resize(k * parameter_block_sizes()[j]);
        jp[j] = J[j].data();
      }
    }
    if (!factor_->Evaluate(parameters, r.data(), jacobians != nullptr ? jp.data() : nullptr)) return false;
    residuals[0] = r[component_];
    for (int j = 0; j < n; ++j) {
      if (jp[j] == nullptr) continue;
      const int d = parameter_block_sizes()[j];
      for (int c = 0; c < d; ++c) jacobians[j][c] = J[j][component_ * d + c];
    }
    return true;
  }

 private:
  const Factor* factor_;
  int component_;
};

ceres::LossFunction* MakeLoss(const RobustKernel& kernel) {
  switch (kernel.type) {
    case LossType::kNone: return nullptr;
    case LossType::kHuber: return new ceres::HuberLoss(kernel.scale);
    case LossType::kPseudoHuber: return new ceres::SoftLOneLoss(kernel.scale);
    case LossType::kCauchy: return new ceres::CauchyLoss(kernel.scale);
  }
  return nullptr;
}

}  // namespace

void BuildCeresProblem(const Problem& problem, std::vector<double>* params, ceres::Problem* ceres_problem) {
  auto block = [&](int v) { return params->data() + problem.parameter_offset(v); };
  for (int v = 0; v < problem.num_variables(); ++v) {
    if (problem.factors_of(v).empty()) continue;  // Ceres rejects blocks outside every residual.
    ceres_problem->AddParameterBlock(block(v), problem.dim(v));
    if (problem.manifold(v) != Manifold::kEuclidean) {
      ceres_problem->SetManifold(block(v), new RiseManifold(problem.manifold(v), problem.dim(v)));
    }
    if (problem.IsConstant(v)) ceres_problem->SetParameterBlockConstant(block(v));
  }
  for (int f = 0; f < problem.num_factors(); ++f) {
    if (problem.IsRemoved(f)) continue;
    std::vector<double*> blocks;
    for (int v : problem.factor(f).variables()) blocks.push_back(block(v));
    const RobustKernel& kernel = problem.kernel(f);
    if (kernel.mode == KernelMode::kPerComponent && kernel.type != LossType::kNone) {
      for (int c = 0; c < problem.factor(f).residual_dim(); ++c) {
        ceres_problem->AddResidualBlock(new FactorCost(problem, f, c), MakeLoss(kernel), blocks);
      }
    } else {
      ceres_problem->AddResidualBlock(new FactorCost(problem, f, -1), MakeLoss(kernel), blocks);
    }
  }
}

}  // namespace rise::internal
