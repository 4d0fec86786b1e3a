// SPDX-License-Identifier: BSD-3-Clause
#include "rise/solve/ceres_reference.h"

#include <algorithm>
#include <memory>
#include <vector>

#include <ceres/ceres.h>
#include <glog/logging.h>

#include "rise/core/so3.h"
#include "rise/core/timer.h"

namespace rise {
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

// The rise Problem as a ceres::Problem over `params` (a copy of its
// parameters); variables no factor touches are left out, as Ceres requires.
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

class Recorder final : public ceres::IterationCallback {
 public:
  Recorder(Summary* summary, const rise::IterationCallback& user) : summary_(summary), user_(user) {}
  ceres::CallbackReturnType operator()(const ceres::IterationSummary& it) override {
    if (it.iteration == 0) return ceres::SOLVER_CONTINUE;  // Ceres's row 0 is the initial state.
    IterationRecord r;
    r.iteration = it.iteration;
    r.cost = it.cost;
    r.cost_change = it.step_is_successful ? it.cost_change : 0.0;
    r.gradient_max_norm = it.gradient_max_norm;
    r.step_norm = it.step_norm;
    r.radius = it.trust_region_radius;
    r.rho = it.relative_decrease;
    r.accepted = it.step_is_successful;
    r.step_kind = StepKind::kNone;
    r.iteration_time_s = it.iteration_time_in_seconds;
    r.cumulative_time_s = it.cumulative_time_in_seconds;
    summary_->records.push_back(r);
    if (user_ && !user_(r)) {
      stopped_ = true;
      return ceres::SOLVER_TERMINATE_SUCCESSFULLY;
    }
    return ceres::SOLVER_CONTINUE;
  }
  bool stopped() const { return stopped_; }

 private:
  bool stopped_ = false;
  Summary* summary_;
  const rise::IterationCallback& user_;
};

}  // namespace

Summary SolveWithCeres(const CeresReferenceOptions& options, Problem* problem) {
  Summary summary;
  summary.method = options.method == CeresReferenceOptions::Method::kDogLeg ? "ceres-dogleg" : "ceres-lm";
  summary.num_threads = options.num_threads;
  if (Status s = options.stop.Validate(); !s.ok()) {
    summary.message = "invalid options: " + s.message();
    return summary;
  }
  Timer timer;
  // Work on a copy of the parameters: on failure the problem keeps its estimate.
  std::vector<double> params = problem->parameters();
  ceres::Problem::Options problem_options;
  problem_options.manifold_ownership = ceres::TAKE_OWNERSHIP;
  ceres::Problem ceres_problem(problem_options);
  auto block = [&](int v) { return params.data() + problem->parameter_offset(v); };
  BuildCeresProblem(*problem, &params, &ceres_problem);

  ceres::Solver::Options so;
  so.linear_solver_type = ceres::SPARSE_SCHUR;
  so.sparse_linear_algebra_library_type = ceres::SUITE_SPARSE;
  auto* ordering = new ceres::ParameterBlockOrdering;
  for (int v = 0; v < problem->num_variables(); ++v) {
    if (problem->factors_of(v).empty()) continue;
    ordering->AddElementToGroup(block(v), problem->role(v) == VariableRole::kPoint ? 0 : 1);
  }
  so.linear_solver_ordering.reset(ordering);
  so.trust_region_strategy_type =
      options.method == CeresReferenceOptions::Method::kDogLeg ? ceres::DOGLEG : ceres::LEVENBERG_MARQUARDT;
  so.dogleg_type = ceres::TRADITIONAL_DOGLEG;
  so.max_num_iterations = options.stop.max_iterations;
  so.function_tolerance = options.stop.function_tolerance;
  so.gradient_tolerance = options.stop.gradient_tolerance;
  so.parameter_tolerance = options.stop.parameter_tolerance;
  so.num_threads = options.num_threads;
  so.logging_type = ceres::SILENT;
  so.minimizer_progress_to_stdout = false;
  Recorder recorder(&summary, options.callback);
  so.callbacks.push_back(&recorder);
  so.update_state_every_iteration = false;

  ceres::Solver::Summary cs;
  // Ceres logs every rejected LM factorization as a glog warning on stderr;
  // rise reports through the Summary instead, so keep glog quiet meanwhile.
  const int saved_minloglevel = FLAGS_minloglevel;
  FLAGS_minloglevel = std::max(saved_minloglevel, 2);
  ceres::Solve(so, &ceres_problem, &cs);
  FLAGS_minloglevel = saved_minloglevel;
  summary.total_time_s = timer.ElapsedSeconds();
  summary.initial_cost = cs.initial_cost;
  summary.final_cost = cs.final_cost;
  summary.iterations = static_cast<int>(summary.records.size());
  // Ceres counts its iteration 0 (the initial point) as a successful step.
  summary.accepted_steps = 0;
  for (const IterationRecord& r : summary.records) summary.accepted_steps += r.accepted;
  summary.linear_solves = cs.num_linear_solves;
  summary.linearize_time_s = cs.jacobian_evaluation_time_in_seconds;
  summary.linear_solve_time_s = cs.linear_solver_time_in_seconds;
  summary.evaluate_time_s = cs.residual_evaluation_time_in_seconds;
  summary.message = cs.message;
  switch (cs.termination_type) {
    case ceres::CONVERGENCE:
    case ceres::USER_SUCCESS:
      summary.termination = TerminationType::kConverged;
      break;
    case ceres::NO_CONVERGENCE:
      summary.termination = TerminationType::kNoConvergence;
      break;
    default:
      summary.termination = TerminationType::kFailure;
      break;
  }
  if (recorder.stopped()) {
    summary.termination = TerminationType::kNoConvergence;
    summary.message = "stopped by callback";
  }
  if (summary.IsSolutionUsable()) problem->set_parameters(params);
  return summary;
}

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
