// SPDX-License-Identifier: BSD-3-Clause
// IncrementalOptions: names, validation and the pose-graph preset.
#include <cmath>
#include <sstream>
#include <string>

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

namespace {

std::string Braced(const VariableThresholds& t) {
  std::ostringstream os;
  os << "{point " << t.point << ", other " << t.other << ", intrinsics " << t.intrinsics << "}";
  return os.str();
}

}  // namespace

Status IncrementalOptions::Validate() const {
  std::ostringstream os;
  auto threshold_ok = [](const VariableThresholds& t, bool finite) {
    for (double x : {t.point, t.other, t.intrinsics}) {
      if (!(x >= 0.0) || (finite && !std::isfinite(x))) return false;
    }
    return true;
  };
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
  } else if (local_cameras < 0) {
    os << "IncrementalOptions::local_cameras = " << local_cameras << ": must be >= 0";
  } else if (global_step_every < 1) {
    os << "IncrementalOptions::global_step_every = " << global_step_every << ": must be >= 1";
  } else if (ordering_window < 1) {
    os << "IncrementalOptions::ordering_window = " << ordering_window << ": must be >= 1";
  } else if (!(singular_tolerance >= 0.0 && singular_tolerance < 1.0)) {
    os << "IncrementalOptions::singular_tolerance = " << singular_tolerance << ": must be in [0, 1)";
  } else if (!(damping_start > 0.0) || !(damping_max >= damping_start)) {
    os << "IncrementalOptions: need 0 < damping_start (" << damping_start << ") <= damping_max (" << damping_max
       << ")";
  } else if (!(regularization >= 0.0 && regularization < 1.0)) {
    os << "IncrementalOptions::regularization = " << regularization << ": must be in [0, 1)";
  } else if (!threshold_ok(relinearize_threshold, false)) {
    os << "IncrementalOptions::relinearize_threshold = " << Braced(relinearize_threshold) << ": must be >= 0";
  } else if (!threshold_ok(wildfire_threshold, true)) {
    os << "IncrementalOptions::wildfire_threshold = " << Braced(wildfire_threshold) << ": must be finite and >= 0";
  } else if (!threshold_ok(back_substitution_threshold, true)) {
    os << "IncrementalOptions::back_substitution_threshold = " << Braced(back_substitution_threshold)
       << ": must be finite and >= 0";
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

IncrementalOptions IncrementalOptions::PoseGraph() {
  IncrementalOptions o;
  o.initial_radius = 1.0;
  o.relinearize_every = 100;
  o.local_cameras = 0;
  o.factorization = IncrementalFactorization::kAuto;
  o.relinearize_threshold = {0.5, 0.5};  // safe for either robustification.
  o.robustification = Robustification::kSqrtCost;
  o.regularization = 0.0;
  o.jacobian_scaling = false;
  return o;
}

}  // namespace rise
