// SPDX-License-Identifier: BSD-3-Clause
#include "rise/solve/batch_solvers.h"

#include <cmath>
#include <sstream>

#include "batch_engine.h"
#include "rise/core/timer.h"
#include "rise/solve/trust_region.h"

namespace rise {
namespace {

Status CheckBatchSettings(const BatchSettings& s, const char* owner) {
  Status status = s.stop.Validate();
  if (!status.ok()) return status;
  std::ostringstream os;
  if (s.num_threads < 1) {
    os << owner << "::settings.num_threads = " << s.num_threads << ": must be >= 1";
  } else if (!(s.regularization >= 0.0) || !(s.max_regularization >= s.regularization)) {
    os << owner << "::settings.regularization = " << s.regularization
       << ": must be >= 0 and <= max_regularization (" << s.max_regularization << ")";
  } else {
    return Status::Ok();
  }
  return Status::InvalidArgument(os.str());
}

// Bookkeeping shared by the three loops: the summary, timers and stop tests.
class Run {
 public:
  Run(const char* method, const BatchSettings& settings, Problem* problem)
      : settings_(settings), engine_(problem, settings), problem_(problem), initial_(problem->parameters()) {
    summary_.method = method;
    summary_.num_threads = settings.num_threads;
    summary_.iterations = 0;
    summary_.accepted_steps = 0;
    summary_.linear_solves = 0;
    summary_.message.clear();
  }

  // Linearizes at the initial estimate; false (with the summary filled) on failure.
  bool Start() {
    summary_.warnings = engine_.StructureWarnings();
    Status status = engine_.Linearize(&summary_);
    summary_.initial_cost = summary_.final_cost = 0.5 * engine_.objective();
    if (!status.ok()) return Fail("initial estimate: " + status.message());
    return true;
  }

  bool Fail(const std::string& message) {
    summary_.termination = TerminationType::kFailure;
    summary_.message = message;
    return false;
  }
  void Finish(TerminationType type, const std::string& message) {
    summary_.termination = type;
    summary_.message = message;
  }
  // Tests on the current linearization (eps1, eps3); true when converged.
  bool GradientOrResidualConverged() {
    const StoppingCriteria& stop = settings_.stop;
    const double g_max = engine_.gradient().size() ? engine_.gradient().cwiseAbs().maxCoeff() : 0.0;
    if (g_max <= stop.gradient_tolerance) {
      Finish(TerminationType::kConverged, "gradient tolerance: |g|_inf = " + Format(g_max) +
                                              " <= " + Format(stop.gradient_tolerance));
      return true;
    }
    if (stop.residual_tolerance > 0.0 && engine_.ResidualMaxNorm() <= stop.residual_tolerance) {
      Finish(TerminationType::kConverged, "residual tolerance: |r|_inf <= " + Format(stop.residual_tolerance));
      return true;
    }
    return false;
  }
  bool StepTooSmall(const Eigen::VectorXd& h) {
    const double eps2 = settings_.stop.parameter_tolerance;
    if (!settings_.stop.relative_parameter_tolerance) {
      if (h.norm() <= eps2) {
        Finish(TerminationType::kConverged, "parameter tolerance: |h| = " + Format(h.norm()) + " <= eps2");
        return true;
      }
      return false;
    }
    if (engine_.StepWithinRelativeTolerance(h, eps2)) {
      Finish(TerminationType::kConverged, "parameter tolerance: |h_v| <= eps2 (|x_v| + eps2) for every variable v (|h| = " +
                                              Format(h.norm()) + ")");
      return true;
    }
    return false;
  }
  bool FunctionConverged(double actual, double objective_before) {
    const double ftol = settings_.stop.function_tolerance;
    if (ftol > 0.0 && std::abs(actual) <= ftol * objective_before) {
      Finish(TerminationType::kConverged, "function tolerance: relative cost decrease " +
                                              Format(actual / objective_before) + " <= " + Format(ftol));
      return true;
    }
    return false;
  }
  // Records one iteration; false when the callback asked to stop.
  bool Record(IterationRecord record) {
    record.iteration = ++summary_.iterations;
    record.cost = 0.5 * engine_.objective();
    record.cumulative_time_s = timer_.ElapsedSeconds();
    record.iteration_time_s = record.cumulative_time_s - last_time_;
    last_time_ = record.cumulative_time_s;
    if (record.accepted) ++summary_.accepted_steps;
    summary_.records.push_back(record);
    summary_.final_cost = record.cost;
    if (settings_.callback && !settings_.callback(record)) {
      Finish(TerminationType::kNoConvergence, "stopped by callback");
      return false;
    }
    return true;
  }
  IterationRecord NewRecord() const {
    IterationRecord r;
    r.gradient_max_norm = engine_.gradient().size() ? engine_.gradient().cwiseAbs().maxCoeff() : 0.0;
    return r;
  }

  Summary Done() {
    if (summary_.termination == TerminationType::kFailure) {
      // The contract: a failed solve leaves the estimate exactly as it was.
      problem_->set_parameters(initial_);
      summary_.final_cost = summary_.initial_cost;
      summary_.total_time_s = timer_.ElapsedSeconds();
      return std::move(summary_);
    }
    summary_.final_cost = 0.5 * engine_.objective();
    summary_.total_time_s = timer_.ElapsedSeconds();
    return std::move(summary_);
  }

  static std::string Format(double v) {
    std::ostringstream os;
    os.precision(4);
    os << v;
    return os.str();
  }

  internal::BatchEngine& engine() { return engine_; }
  Summary& summary() { return summary_; }
  const BatchSettings& settings() const { return settings_; }

 private:
  const BatchSettings& settings_;
  internal::BatchEngine engine_;
  Problem* problem_;
  std::vector<double> initial_;
  Summary summary_;
  Timer timer_;
  double last_time_ = 0.0;
};

Summary InvalidOptions(const char* method, const Status& status) {
  Summary s;
  s.method = method;
  s.message = "invalid options: " + status.message();
  return s;
}

}  // namespace

Status StoppingCriteria::Validate() const {
  std::ostringstream os;
  if (max_iterations < 0) {
    os << "StoppingCriteria::max_iterations = " << max_iterations << ": must be >= 0";
  } else if (!(gradient_tolerance >= 0.0)) {
    os << "StoppingCriteria::gradient_tolerance = " << gradient_tolerance << ": must be >= 0";
  } else if (!(parameter_tolerance >= 0.0)) {
    os << "StoppingCriteria::parameter_tolerance = " << parameter_tolerance << ": must be >= 0";
  } else if (!(residual_tolerance >= 0.0)) {
    os << "StoppingCriteria::residual_tolerance = " << residual_tolerance << ": must be >= 0";
  } else if (!(function_tolerance >= 0.0 && function_tolerance < 1.0)) {
    os << "StoppingCriteria::function_tolerance = " << function_tolerance << ": must be in [0, 1)";
  } else {
    return Status::Ok();
  }
  return Status::InvalidArgument(os.str());
}

DogLegOptions DogLegOptions::PaperPreset() {
  DogLegOptions o;
  o.initial_radius = 1.0;
  o.settings.stop.gradient_tolerance = 0.01;
  o.settings.stop.parameter_tolerance = 0.01;
  o.settings.stop.relative_parameter_tolerance = false;
  o.settings.stop.residual_tolerance = 0.01;
  o.settings.stop.function_tolerance = 0.0;
  o.settings.stop.max_iterations = 500;
  o.settings.jacobian_scaling = false;
  return o;
}

Status DogLegOptions::Validate() const {
  if (!(initial_radius > 0.0) || !std::isfinite(initial_radius)) {
    return Status::InvalidArgument("DogLegOptions::initial_radius = " + Run::Format(initial_radius) +
                                   ": must be finite and > 0");
  }
  if (!(max_radius >= initial_radius)) {
    return Status::InvalidArgument("DogLegOptions::max_radius = " + Run::Format(max_radius) +
                                   ": must be >= initial_radius");
  }
  return CheckBatchSettings(settings, "DogLegOptions");
}

GaussNewtonOptions GaussNewtonOptions::PaperPreset() {
  GaussNewtonOptions o;
  o.settings = DogLegOptions::PaperPreset().settings;
  return o;
}

Status GaussNewtonOptions::Validate() const { return CheckBatchSettings(settings, "GaussNewtonOptions"); }

LevenbergMarquardtOptions LevenbergMarquardtOptions::PaperPreset() {
  LevenbergMarquardtOptions o;
  o.initial_lambda = 1e-6;
  o.lambda_factor = 10.0;
  o.settings = DogLegOptions::PaperPreset().settings;
  return o;
}

Status LevenbergMarquardtOptions::Validate() const {
  if (!(initial_lambda > 0.0) || !(lambda_factor > 1.0) || !(max_lambda > initial_lambda)) {
    return Status::InvalidArgument("LevenbergMarquardtOptions: need initial_lambda > 0 (" +
                                   Run::Format(initial_lambda) + "), lambda_factor > 1 (" +
                                   Run::Format(lambda_factor) + ") and max_lambda > initial_lambda");
  }
  return CheckBatchSettings(settings, "LevenbergMarquardtOptions");
}

Summary SolveDogLeg(const DogLegOptions& options, Problem* problem) {
  if (Status s = options.Validate(); !s.ok()) return InvalidOptions("dogleg", s);
  Run run("dogleg", options.settings, problem);
  internal::BatchEngine& engine = run.engine();
  if (!run.Start()) return run.Done();
  if (run.GradientOrResidualConverged()) return run.Done();
  const Eigen::VectorXd* s = &engine.scale();
  double delta = options.initial_radius;
  bool need_steps = true;
  Eigen::VectorXd y_gn, y_sd, h_gn, Jv;
  std::vector<double> proposed;
  for (;;) {
    if (run.summary().iterations >= options.settings.stop.max_iterations) {
      run.Finish(TerminationType::kNoConvergence, "maximum iterations reached");
      break;
    }
    if (need_steps) {
      Status status = engine.SolveGaussNewton(&h_gn, &run.summary());
      if (!status.ok()) {
        run.Fail("Gauss-Newton step: " + status.message());
        break;
      }
      // Steepest descent in the scaled variables y = h / s: g_y = s.g,
      // alpha = |g_y|^2 / |J s g_y|^2 (eq. 25), y_sd = -alpha g_y.
      const Eigen::VectorXd g_y = s->cwiseProduct(engine.gradient());
      engine.jacobian().Multiply(s->cwiseProduct(g_y), &Jv, options.settings.num_threads);
      const double alpha = SteepestDescentScale(g_y.squaredNorm(), Jv.squaredNorm());
      y_sd = -alpha * g_y;
      y_gn = h_gn.cwiseQuotient(*s);
      need_steps = false;
    }
    const DogLegStep step = ComputeDogLegStep(y_gn, y_sd, delta);
    const Eigen::VectorXd h = s->cwiseProduct(step.h);
    if (run.StepTooSmall(h)) break;
    const double predicted = engine.PredictedReduction(h);
    engine.Retract(h, &proposed);
    const double before = engine.objective();
    const double after = engine.ObjectiveAt(proposed, &run.summary());
    const double actual = before - after;
    IterationRecord record = run.NewRecord();
    record.rho = GainRatio(actual, predicted);
    record.step_norm = step.h.norm();
    record.radius = delta;
    record.step_kind = step.kind;
    record.accepted = record.rho > 0.0;  // Algorithm 3, line 14.
    delta = std::min(UpdateTrustRadius(record.rho, record.step_norm, delta), options.max_radius);
    if (!record.accepted && step.kind == StepKind::kGaussNewton) delta = HalveBelowStep(delta, record.step_norm);
    if (record.accepted) {
      Status status = engine.CommitAndLinearize(proposed, after, &run.summary());
      if (!status.ok()) {
        run.Fail(status.message());
        break;
      }
      record.cost_change = 0.5 * actual;
      need_steps = true;
    }
    if (!run.Record(record)) break;
    if (record.accepted && (run.GradientOrResidualConverged() || run.FunctionConverged(actual, before))) break;
    if (delta < options.min_radius) {
      run.Finish(TerminationType::kConverged, "trust region radius " + Run::Format(delta) + " below minimum");
      break;
    }
    if (!options.settings.stop.relative_parameter_tolerance && delta <= options.settings.stop.parameter_tolerance) {
      run.Finish(TerminationType::kConverged, "parameter tolerance: Delta = " + Run::Format(delta) + " <= eps2");
      break;
    }
  }
  return run.Done();
}

Summary SolveGaussNewton(const GaussNewtonOptions& options, Problem* problem) {
  if (Status s = options.Validate(); !s.ok()) return InvalidOptions("gn", s);
  Run run("gn", options.settings, problem);
  internal::BatchEngine& engine = run.engine();
  if (!run.Start()) return run.Done();
  if (run.GradientOrResidualConverged()) return run.Done();
  Eigen::VectorXd h;
  std::vector<double> proposed;
  for (;;) {
    if (run.summary().iterations >= options.settings.stop.max_iterations) {
      run.Finish(TerminationType::kNoConvergence, "maximum iterations reached");
      break;
    }
    Status status = engine.SolveGaussNewton(&h, &run.summary());
    if (!status.ok()) {
      run.Fail("Gauss-Newton step: " + status.message());
      break;
    }
    if (run.StepTooSmall(h)) break;
    const double predicted = engine.PredictedReduction(h);
    engine.Retract(h, &proposed);
    const double before = engine.objective();
    IterationRecord record = run.NewRecord();
    record.step_norm = h.cwiseQuotient(engine.scale()).norm();
    record.step_kind = StepKind::kGaussNewton;
    record.accepted = true;  // No look-ahead: the paper's GN baseline takes every step.
    engine.Commit(proposed);
    status = engine.Linearize(&run.summary());
    if (!status.ok()) {
      run.Fail("after step " + std::to_string(run.summary().iterations + 1) + ": " + status.message());
      break;
    }
    const double actual = before - engine.objective();
    record.rho = GainRatio(actual, predicted);
    record.cost_change = 0.5 * actual;
    if (!run.Record(record)) break;
    if (run.GradientOrResidualConverged()) break;
    if (actual >= 0.0 && run.FunctionConverged(actual, before)) break;
  }
  return run.Done();
}

Summary SolveLevenbergMarquardt(const LevenbergMarquardtOptions& options, Problem* problem) {
  if (Status s = options.Validate(); !s.ok()) return InvalidOptions("lm", s);
  Run run("lm", options.settings, problem);
  internal::BatchEngine& engine = run.engine();
  if (!run.Start()) return run.Done();
  if (run.GradientOrResidualConverged()) return run.Done();
  double lambda = options.initial_lambda;
  Eigen::VectorXd h;
  std::vector<double> proposed;
  for (;;) {
    if (run.summary().iterations >= options.settings.stop.max_iterations) {
      run.Finish(TerminationType::kNoConvergence, "maximum iterations reached");
      break;
    }
    IterationRecord record = run.NewRecord();
    record.radius = lambda;
    record.step_kind = StepKind::kLevenbergMarquardt;
    Status status = engine.SolveDamped(lambda, &h, &run.summary());
    if (!status.ok()) {
      // A damped system that is still indefinite: damp harder (HZ A6.2's retry).
      record.rho = -1.0;
      lambda *= options.lambda_factor;
      if (!run.Record(record)) break;
      if (lambda > options.max_lambda) {
        run.Fail("damped system not positive definite up to lambda = " + Run::Format(options.max_lambda) + ": " +
                 status.message());
        break;
      }
      continue;
    }
    if (run.StepTooSmall(h)) break;
    const double predicted = engine.PredictedReduction(h);
    engine.Retract(h, &proposed);
    const double before = engine.objective();
    const double after = engine.ObjectiveAt(proposed, &run.summary());
    const double actual = before - after;
    record.rho = GainRatio(actual, predicted);
    record.step_norm = h.cwiseQuotient(engine.scale()).norm();
    record.accepted = std::isfinite(after) && after < before;
    if (record.accepted) {
      status = engine.CommitAndLinearize(proposed, after, &run.summary());
      if (!status.ok()) {
        run.Fail(status.message());
        break;
      }
      record.cost_change = 0.5 * actual;
      lambda /= options.lambda_factor;
    } else {
      lambda *= options.lambda_factor;
    }
    if (!run.Record(record)) break;
    if (record.accepted && (run.GradientOrResidualConverged() || run.FunctionConverged(actual, before))) break;
    if (lambda > options.max_lambda) {
      run.Finish(TerminationType::kConverged, "lambda above " + Run::Format(options.max_lambda) +
                                                  ": no descent step left");
      break;
    }
  }
  return run.Done();
}

}  // namespace rise
