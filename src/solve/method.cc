// SPDX-License-Identifier: BSD-3-Clause
// The one place that maps a Method onto its solver and its options.
#include "rise/solve/method.h"

#include "rise/core/check.h"
#include "rise/solve/batch_solvers.h"
#include "rise/solve/ceres_reference.h"

namespace rise {
namespace {

void Configure(const SolveOptions& options, BatchSettings* s) {
  if (options.max_iterations >= 0) s->stop.max_iterations = options.max_iterations;
  s->num_threads = options.num_threads;
  s->linear_solver = options.linear_solver;
  s->robustification = options.robustification;
  s->callback = options.callback;
}

template <typename Options>
Options Configured(const SolveOptions& options) {
  Options o = options.paper_preset ? Options::PaperPreset() : Options();
  Configure(options, &o.settings);
  return o;
}

CeresReferenceOptions CeresOptions(const SolveOptions& options) {
  CeresReferenceOptions o;
  o.method = options.method == Method::kCeresDogLeg ? CeresReferenceOptions::Method::kDogLeg
                                                    : CeresReferenceOptions::Method::kLevenbergMarquardt;
  if (options.max_iterations >= 0) o.stop.max_iterations = options.max_iterations;
  o.num_threads = options.num_threads;
  o.callback = options.callback;
  return o;
}

}  // namespace

const std::vector<Method>& AllMethods() {
  static const std::vector<Method> all = {Method::kDogLeg,
                                          Method::kGaussNewton,
                                          Method::kLevenbergMarquardt,
                                          Method::kCeresLevenbergMarquardt,
                                          Method::kCeresDogLeg,
                                          Method::kRise,
                                          Method::kIsam};
  return all;
}

const char* MethodName(Method method) {
  switch (method) {
    case Method::kDogLeg: return "dogleg";
    case Method::kGaussNewton: return "gn";
    case Method::kLevenbergMarquardt: return "lm";
    case Method::kCeresLevenbergMarquardt: return "ceres-lm";
    case Method::kCeresDogLeg: return "ceres-dogleg";
    case Method::kRise: return "rise";
    case Method::kIsam: return "isam";
  }
  return "?";
}

Result<Method> ParseMethod(const std::string& name) {
  std::string valid;
  for (Method m : AllMethods()) {
    if (name == MethodName(m)) return m;
    valid += (valid.empty() ? "" : ", ") + std::string(MethodName(m));
  }
  return Status::InvalidArgument("unknown method '" + name + "': expected one of " + valid);
}

bool IsIncremental(Method method) { return method == Method::kRise || method == Method::kIsam; }

bool IsCeres(Method method) { return method == Method::kCeresLevenbergMarquardt || method == Method::kCeresDogLeg; }

IncrementalMethod IncrementalMethodOf(Method method) {
  RISE_CHECK(IsIncremental(method)) << MethodName(method) << " is not incremental";
  return method == Method::kRise ? IncrementalMethod::kRise : IncrementalMethod::kIsam;
}

Status SolveOptions::Validate() const {
  switch (method) {
    case Method::kDogLeg: return Configured<DogLegOptions>(*this).Validate();
    case Method::kGaussNewton: return Configured<GaussNewtonOptions>(*this).Validate();
    case Method::kLevenbergMarquardt: return Configured<LevenbergMarquardtOptions>(*this).Validate();
    case Method::kCeresLevenbergMarquardt:
    case Method::kCeresDogLeg: return CeresOptions(*this).stop.Validate();
    case Method::kRise:
    case Method::kIsam: break;  // the batch settings are not used.
  }
  if (num_threads < 1) {
    return Status::InvalidArgument("SolveOptions::num_threads = " + std::to_string(num_threads) + ": must be >= 1");
  }
  return Status::Ok();
}

Summary Solve(const SolveOptions& options, Problem* problem) {
  switch (options.method) {
    case Method::kDogLeg: return SolveDogLeg(Configured<DogLegOptions>(options), problem);
    case Method::kGaussNewton: return SolveGaussNewton(Configured<GaussNewtonOptions>(options), problem);
    case Method::kLevenbergMarquardt:
      return SolveLevenbergMarquardt(Configured<LevenbergMarquardtOptions>(options), problem);
    case Method::kCeresLevenbergMarquardt:
    case Method::kCeresDogLeg: return SolveWithCeres(CeresOptions(options), problem);
    case Method::kRise:
    case Method::kIsam: break;
  }
  Summary summary;
  summary.method = MethodName(options.method);
  summary.message = std::string("invalid options: ") + MethodName(options.method) +
                    " is incremental: it is fed a step at a time (rise/online/solve.h), not given a whole Problem";
  return summary;
}

}  // namespace rise
