// SPDX-License-Identifier: BSD-3-Clause
#include "rise/solve/trust_region.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace rise {

DogLegStep ComputeDogLegStep(const Eigen::VectorXd& h_gn, const Eigen::VectorXd& h_sd, double delta) {
  DogLegStep step;
  // stableNorm: a GN step along a near-null direction can exceed 1e154, where
  // the squared norm overflows.
  const double gn_norm = h_gn.stableNorm();
  if (gn_norm <= delta) {
    step.h = h_gn;
    step.kind = StepKind::kGaussNewton;
    step.beta = 1.0;
    return step;
  }
  const double sd_norm = h_sd.stableNorm();
  if (sd_norm >= delta) {
    step.h = (delta / sd_norm) * h_sd;
    step.kind = StepKind::kSteepestDescent;
    step.beta = 0.0;
    return step;
  }
  // |h_sd + t u| = delta along the unit direction u = (h_gn - h_sd) / U, then
  // beta = t / U: every square involved is of the size of delta^2, so neither
  // a huge h_gn (U ~ 1e300) nor a tiny delta overflows or underflows.
  //   t^2 + 2 c t - (delta^2 - A) = 0,  A = |h_sd|^2,  c = h_sd . u.
  const Eigen::VectorXd diff = h_gn - h_sd;
  const double U = diff.stableNorm();
  double beta = 1.0;
  if (U > 0.0 && std::isfinite(U)) {
    const Eigen::VectorXd u = diff / U;
    const double A = sd_norm * sd_norm;
    const double c = h_sd.dot(u);
    const double rest = delta * delta - A;  // > 0 here.
    const double disc = std::sqrt(std::max(0.0, c * c + rest));
    // Pick the root's form without cancellation between -c and disc.
    const double t = c <= 0.0 ? disc - c : rest / (c + disc);
    beta = t / U;
  }
  if (!std::isfinite(beta)) beta = 0.0;
  beta = std::clamp(beta, 0.0, 1.0);
  // h_sd = 0 (g = 0, or no curvature along g) lands here too: beta = delta / |h_gn|.
  step.h = h_sd + beta * diff;
  step.kind = StepKind::kBlend;
  step.beta = beta;
  return step;
}

double UpdateTrustRadius(double rho, double step_norm, double delta) {
  if (rho > 0.75) return std::max(delta, 3.0 * step_norm);
  if (rho < 0.25) return 0.5 * delta;
  return delta;
}

double HalveBelowStep(double delta, double step_norm) {
  if (!(step_norm > 0.0) || !std::isfinite(step_norm) || !std::isfinite(delta)) return delta;
  while (delta >= step_norm) delta *= 0.5;
  return delta;
}

double GainRatio(double actual_reduction, double predicted_reduction) {
  if (!std::isfinite(actual_reduction)) return -std::numeric_limits<double>::infinity();
  if (!(predicted_reduction > 0.0) || !std::isfinite(predicted_reduction)) {
    return actual_reduction > 0.0 ? 0.5 : -1.0;
  }
  return actual_reduction / predicted_reduction;
}

double SteepestDescentScale(double g_squared_norm, double Jg_squared_norm) {
  if (!(g_squared_norm > 0.0) || !(Jg_squared_norm > 0.0)) return 0.0;
  const double alpha = g_squared_norm / Jg_squared_norm;
  return std::isfinite(alpha) ? alpha : 0.0;
}

}  // namespace rise
