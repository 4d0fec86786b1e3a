// SPDX-License-Identifier: BSD-3-Clause
#include "batch_engine.h"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <utility>
#include <vector>

#include "rise/core/timer.h"

namespace rise::internal {
namespace {

// How far above its kind's median norm a variable is named as out of range.
constexpr double kOutOfRangeFactor = 1e6;

}  // namespace

BatchEngine::BatchEngine(Problem* problem, const BatchSettings& settings)
    : problem_(problem),
      settings_(settings),
      layout_(MakeParameterLayout(*problem, settings.linear_solver.type == LinearSolverType::kSchur)),
      jacobian_(*problem, layout_) {
  LinearSolverOptions lso = settings.linear_solver;
  lso.num_threads = settings.num_threads;
  solver_ = MakeLinearSolver(*problem, layout_, lso);
}

Status BatchEngine::Linearize(Summary* summary, double known_objective) {
  Timer timer;
  Status status = jacobian_.Evaluate(*problem_, settings_.num_threads, settings_.robustification);
  if (status.ok()) {
    jacobian_.TransposeMultiply(jacobian_.residuals(), &g_, settings_.num_threads);
    jacobian_.ColumnSquaredNorms(&diag_, settings_.num_threads);
    // |r~|^2 is the objective only for kSqrtCost; evaluate C itself otherwise.
    if (settings_.robustification == Robustification::kSqrtCost) {
      objective_ = jacobian_.residuals().squaredNorm();
    } else {
      objective_ = known_objective >= 0.0 ? known_objective : problem_->Objective(settings_.num_threads);
    }
    if (scale_.size() != diag_.size() || settings_.rescale_every_iteration) {
      if (settings_.jacobian_scaling) {
        scale_ = (1.0 / (1.0 + diag_.array().sqrt())).matrix();
      } else {
        scale_ = Eigen::VectorXd::Ones(diag_.size());
      }
    }
  }
  summary->linearize_time_s += timer.ElapsedSeconds();
  return status;
}

Status BatchEngine::SolveGaussNewton(Eigen::VectorXd* h, Summary* summary) {
  Timer timer;
  Status status;
  // Restart each linearization from the configured mu: escalation is a local
  // remedy for one ill-conditioned system, not a permanent damping.
  for (double mu = settings_.regularization;; mu *= 10.0) {
    Eigen::VectorXd D(diag_.size());
    if (mu > 0.0) {
      const Eigen::ArrayXd s2 = scale_.array().square();
      D = (mu * (diag_.array() * s2).max(1e-6).min(1e32) / s2).matrix();
    } else {
      D.setZero();
    }
    status = solver_->Solve(jacobian_, D, h);
    ++summary->linear_solves;
    if (status.ok() || mu == 0.0 || mu * 10.0 > settings_.max_regularization) break;
    std::ostringstream os;
    os << "GN system not positive definite at mu = " << mu << " (" << status.message() << "); retrying with mu = "
       << mu * 10.0;
    if (summary->warnings.size() < 20) summary->warnings.push_back(os.str());
  }
  summary->linear_solve_time_s += timer.ElapsedSeconds();
  return status;
}

Status BatchEngine::SolveDamped(double lambda, Eigen::VectorXd* h, Summary* summary) {
  Timer timer;
  const Eigen::VectorXd D = (lambda / scale_.array().square()).matrix();
  Status status = solver_->Solve(jacobian_, D, h);
  ++summary->linear_solves;
  summary->linear_solve_time_s += timer.ElapsedSeconds();
  return status;
}

double BatchEngine::PredictedReduction(const Eigen::VectorXd& h) const {
  Eigen::VectorXd Jh;
  jacobian_.Multiply(h, &Jh, settings_.num_threads);
  return -(2.0 * g_.dot(h) + Jh.squaredNorm());
}

void BatchEngine::Retract(const Eigen::VectorXd& h, std::vector<double>* out) const {
  *out = problem_->parameters();
  for (int v = 0; v < problem_->num_variables(); ++v) {
    const int col = layout_.offset[v];
    if (col < 0) continue;
    const int o = problem_->parameter_offset(v);
    Problem::Plus(problem_->manifold(v), problem_->dim(v), problem_->values(v), h.data() + col, out->data() + o);
  }
}

double BatchEngine::ObjectiveAt(const std::vector<double>& parameters, Summary* summary) const {
  Timer timer;
  const double value = problem_->Objective(settings_.num_threads, parameters.data());
  summary->evaluate_time_s += timer.ElapsedSeconds();
  return value;
}

double BatchEngine::ResidualMaxNorm() const {
  return jacobian_.residuals().size() ? jacobian_.residuals().cwiseAbs().maxCoeff() : 0.0;
}

bool BatchEngine::StepWithinRelativeTolerance(const Eigen::VectorXd& h, double eps2) const {
  for (int v = 0; v < problem_->num_variables(); ++v) {
    const int offset = layout_.offset[v];
    if (offset < 0) continue;
    const int dim = problem_->dim(v);
    const double x = Eigen::Map<const Eigen::VectorXd>(problem_->values(v), dim).stableNorm();  // no overflow at 1e200
    if (!(h.segment(offset, dim).norm() <= eps2 * (x + eps2))) return false;  // a NaN step fails too
  }
  return true;
}

std::vector<std::string> BatchEngine::StructureWarnings() const {
  std::vector<std::string> warnings;
  int weak = 0, unobserved = 0;
  std::string first;
  for (int v : layout_.eliminated) {
    if (problem_->LostAllFactors(v)) continue;  // taken out on purpose (an outlier's point): held.
    const size_t n = problem_->factors_of(v).size();
    if (n == 0) ++unobserved;
    if (n < 2) {
      if (weak == 0) first = problem_->VariableName(v);
      ++weak;
    }
  }
  for (int v : layout_.reduced) unobserved += problem_->factors_of(v).empty() && !problem_->LostAllFactors(v);
  if (weak > 0) {
    std::ostringstream os;
    os << weak << " points (first: " << first << ") have fewer than 2 observations: their depth is"
       << " unobservable and held only by the GN regularization";
    warnings.push_back(os.str());
  }
  if (unobserved > 0) {
    warnings.push_back(std::to_string(unobserved) + " free variables are touched by no factor: they do not move");
  }
  // A value far out of its kind's range (a point 1e200 away, a focal length
  // of 1e12) leaves its own factors flat or dominant; the solve goes on, but
  // the user should know which one it is.
  std::vector<std::vector<std::pair<double, int>>> norms_by_role(kNumVariableRoles);
  for (int v = 0; v < problem_->num_variables(); ++v) {
    if (layout_.offset[v] < 0) continue;
    const double x = Eigen::Map<const Eigen::VectorXd>(problem_->values(v), problem_->dim(v)).stableNorm();
    norms_by_role[static_cast<int>(problem_->role(v))].emplace_back(x, v);
  }
  for (std::vector<std::pair<double, int>>& norms : norms_by_role) {
    if (norms.size() < 3) continue;
    std::vector<double> sorted;
    for (const auto& [x, v] : norms) sorted.push_back(x);
    std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
    const double median = std::max(sorted[sorted.size() / 2], 1.0);
    int count = 0;
    std::pair<double, int> largest{0.0, -1};
    for (const auto& entry : norms) {
      if (entry.first > kOutOfRangeFactor * median) {
        ++count;
        largest = std::max(largest, entry);
      }
    }
    if (count > 0) {
      std::ostringstream os;
      os << count << " variable(s) out of their kind's range: " << problem_->VariableName(largest.second)
         << " has |x| = " << largest.first << " against a median of " << median
         << " (convergence is tested per variable, but check this value)";
      warnings.push_back(os.str());
    }
  }
  return warnings;
}

}  // namespace rise::internal
