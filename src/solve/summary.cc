// SPDX-License-Identifier: BSD-3-Clause
#include "rise/solve/summary.h"

#include <cstdio>

namespace rise {

const char* TerminationTypeName(TerminationType type) {
  switch (type) {
    case TerminationType::kConverged: return "converged";
    case TerminationType::kNoConvergence: return "no_convergence";
    case TerminationType::kFailure: return "failure";
  }
  return "unknown";
}

const char* StepKindName(StepKind kind) {
  switch (kind) {
    case StepKind::kGaussNewton: return "gn";
    case StepKind::kSteepestDescent: return "sd";
    case StepKind::kBlend: return "blend";
    case StepKind::kLevenbergMarquardt: return "lm";
    case StepKind::kNone: return "none";
  }
  return "unknown";
}

std::string Summary::BriefReport() const {
  char buf[512];
  std::snprintf(buf, sizeof(buf), "%s: %s (%s), cost %.6e -> %.6e, %d iterations (%d accepted), %.3f s",
                method.c_str(), TerminationTypeName(termination), message.c_str(), initial_cost, final_cost,
                iterations, accepted_steps, total_time_s);
  return buf;
}

}  // namespace rise
