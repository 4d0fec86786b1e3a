// SPDX-License-Identifier: BSD-3-Clause
#include "rise/solve/trust_region.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace rise {

DogLegStep ComputeDogLegStep(const Eigen::VectorXd& h_gn, const Eigen::VectorXd& h_sd, double delta) {
  DogLegStep step;
  const double gn_norm = h_gn.norm();
  if (gn_norm <= delta) {
    step.h = h_gn;
    step.kind = StepKind::kGaussNewton;
    step.beta = 1.0;
    return step;
  }
  const double sd_norm = h_sd.norm();
  if (sd_norm >= delta || sd_norm == 0.0) {
    // sd_norm == 0 (g = 0 or no curvature) leaves only the GN direction, cut to the boundary.
    const Eigen::VectorXd& dir = sd_norm == 0.0 ? h_gn : h_sd;
    const double norm = sd_norm == 0.0 ? gn_norm : sd_norm;
    step.h = (delta / norm) * dir;
    step.kind = sd_norm == 0.0 ? StepKind::kGaussNewton : StepKind::kSteepestDescent;
    step.beta = 0.0;
    return step;
  }
  // |a + beta (b - a)|^2 = delta^2 with a = h_sd, b = h_gn: B beta^2 + 2 c beta - (delta^2 - A) = 0.
  const Eigen::VectorXd diff = h_gn - h_sd;
  const double A = sd_norm * sd_norm;
  const double B = diff.squaredNorm();
  const double c = h_sd.dot(diff);
  const double rest = delta * delta - A;  // > 0 here.
  const double disc = std::sqrt(std::max(0.0, c * c + B * rest));
  double beta;
  // Pick the form without cancellation between -c and disc.
  if (c <= 0.0) {
    beta = B > 0.0 ? (disc - c) / B : 1.0;
  } else {
    beta = rest / (c + disc);
  }
  if (!std::isfinite(beta)) beta = 0.0;
  beta = std::clamp(beta, 0.0, 1.0);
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
