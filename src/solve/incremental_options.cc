// SPDX-License-Identifier: BSD-3-Clause
// IncrementalOptions: names, validation and the online bundle adjustment preset.
#include <cmath>
#include <sstream>

#include "rise/solve/incremental.h"

namespace rise {

const char* IncrementalMethodName(IncrementalMethod method) {
  return method == IncrementalMethod::kRise ? "rise" : "isam";
}

const char* IncrementalFactorizationName(IncrementalFactorization factorization) {
  switch (factorization) {
    case IncrementalFactorization::kAuto: return "auto";
    case IncrementalFactorization::kRowSparse: return "row-sparse";
    case IncrementalFactorization::kSchur: return "schur";
  }
  return "?";
}

Status IncrementalOptions::Validate() const {
  std::ostringstream os;
  auto threshold_ok = [](const VariableThresholds& t) { return t.point >= 0.0 && t.other >= 0.0; };
  if (!(initial_radius > 0.0) || !std::isfinite(initial_radius)) {
    os << "IncrementalOptions::initial_radius = " << initial_radius << ": must be finite and > 0";
  } else if (!(max_radius >= initial_radius)) {
    os << "IncrementalOptions::max_radius = " << max_radius << ": must be >= initial_radius";
  } else if (relinearize_every < 0) {
    os << "IncrementalOptions::relinearize_every = " << relinearize_every << ": must be >= 0";
  } else if (!(relinearize_model_error >= 0.0) || !std::isfinite(relinearize_model_error)) {
    os << "IncrementalOptions::relinearize_model_error = " << relinearize_model_error << ": must be finite and >= 0";
  } else if (!(reorder_work_ratio >= 0.0) || !std::isfinite(reorder_work_ratio)) {
    os << "IncrementalOptions::reorder_work_ratio = " << reorder_work_ratio << ": must be finite and >= 0";
  } else if (ordering_window < 1) {
    os << "IncrementalOptions::ordering_window = " << ordering_window << ": must be >= 1";
  } else if (!(singular_tolerance >= 0.0 && singular_tolerance < 1.0)) {
    os << "IncrementalOptions::singular_tolerance = " << singular_tolerance << ": must be in [0, 1)";
  } else if (!(damping_start > 0.0) || !(damping_max >= damping_start)) {
    os << "IncrementalOptions: need 0 < damping_start (" << damping_start << ") <= damping_max (" << damping_max
       << ")";
  } else if (!(regularization >= 0.0 && regularization < 1.0)) {
    os << "IncrementalOptions::regularization = " << regularization << ": must be in [0, 1)";
  } else if (!threshold_ok(relinearize_threshold)) {
    os << "IncrementalOptions::relinearize_threshold = {" << relinearize_threshold.point << ", "
       << relinearize_threshold.other << "}: must be >= 0";
  } else if (!threshold_ok(wildfire_threshold) || !std::isfinite(wildfire_threshold.point) ||
             !std::isfinite(wildfire_threshold.other)) {
    os << "IncrementalOptions::wildfire_threshold = {" << wildfire_threshold.point << ", " << wildfire_threshold.other
       << "}: must be finite and >= 0";
  } else if (!threshold_ok(back_substitution_threshold) || !std::isfinite(back_substitution_threshold.point) ||
             !std::isfinite(back_substitution_threshold.other)) {
    os << "IncrementalOptions::back_substitution_threshold = {" << back_substitution_threshold.point << ", "
       << back_substitution_threshold.other << "}: must be finite and >= 0";
  } else if (!(full_relinearization_fraction >= 0.0 && full_relinearization_fraction <= 1.0)) {
    os << "IncrementalOptions::full_relinearization_fraction = " << full_relinearization_fraction
       << ": must be in [0, 1]";
  } else if (num_threads < 1) {
    os << "IncrementalOptions::num_threads = " << num_threads << ": must be >= 1";
  } else {
    return Status::Ok();
  }
  return Status::InvalidArgument(os.str());
}

IncrementalOptions IncrementalOptions::OnlineBundleAdjustment() {
  IncrementalOptions o;
  // Points eliminated first, a dense root of cameras: a camera appended
  // after its points causes no fill across them (the row-sparse R had to be
  // relinearized at every camera: 40 s vs 6 s on ladybug-49-shrink, every 5
  // cameras vs every camera). Relinearization is fluid: only what moved.
  o.factorization = IncrementalFactorization::kSchur;
  o.relinearize_every = 0;
  // IRLS: weights frozen at the linearization point still majorize the
  // concave kernel, so a stale linearization stays a safe model (the sqrt(C)
  // one turns nonlinear at the kernel's 1 px scale: with the thresholds
  // below it ended ladybug-73 at 9x the batch cost; it needs 0.5, where 56 of
  // 72 updates fall back to full relinearizations).
  o.robustification = Robustification::kIrls;
  // Relinearize a variable once its step moves its factors' residuals by
  // 16 px RMS (scaled metric, per factor): measured on the BAL ladder, 8 cost
  // time with no gain, 32 ended ladybug-73 at +0.96% after 91 final
  // iterations (docs/benchmarks.md).
  o.relinearize_threshold = {16.0, 16.0};
  o.jacobian_scaling = true;
  o.initial_radius = 1e4;  // in the scaled metric, as the batch dog-leg (Ceres's default).
  // While few views pin each camera a prior of 1e-4 J_i.J_i per column keeps
  // the steps sane (final batch iterations use the batch solvers' 1e-8).
  o.regularization = 1e-4;
  return o;
}

}  // namespace rise
