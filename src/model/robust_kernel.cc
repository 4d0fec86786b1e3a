// SPDX-License-Identifier: BSD-3-Clause
#include "rise/model/robust_kernel.h"

#include <cmath>
#include <limits>
#include <sstream>

namespace rise {

void RobustKernel::Evaluate(double s, double rho[3]) const {
  const double b = scale, b2 = scale * scale;
  switch (type) {
    case LossType::kNone:
      rho[0] = s, rho[1] = 1.0, rho[2] = 0.0;
      return;
    case LossType::kHuber:
      if (s <= b2) {
        rho[0] = s, rho[1] = 1.0, rho[2] = 0.0;
      } else {
        const double r = std::sqrt(s);
        rho[0] = 2.0 * b * r - b2, rho[1] = b / r, rho[2] = -0.5 * b / (s * r);
      }
      return;
    case LossType::kPseudoHuber: {
      const double q = std::sqrt(1.0 + s / b2);
      // 2 b^2 (q - 1) = 2 s / (q + 1): no cancellation for small s.
      rho[0] = 2.0 * s / (q + 1.0), rho[1] = 1.0 / q, rho[2] = -0.5 / (b2 * q * q * q);
      return;
    }
    case LossType::kCauchy: {
      const double u = 1.0 + s / b2;
      rho[0] = b2 * std::log1p(s / b2), rho[1] = 1.0 / u, rho[2] = -1.0 / (b2 * u * u);
      return;
    }
  }
}

double RobustKernel::Rho(double s) const {
  double rho[3];
  Evaluate(s, rho);
  return rho[0];
}

void RobustKernel::Weight(double s, double* w, double* dw_ds) const {
  const double b2 = scale * scale;
  switch (type) {
    case LossType::kNone:
      *w = 1.0, *dw_ds = 0.0;
      return;
    case LossType::kHuber:
      if (s <= b2) {
        *w = 1.0, *dw_ds = 0.0;
      } else {
        // w^2 = 2b/r - b^2/s with r = sqrt(s).
        const double r = std::sqrt(s), b = scale;
        *w = std::sqrt(2.0 * b / r - b2 / s);
        *dw_ds = (-b / (r * s) + b2 / (s * s)) / (2.0 * *w);
      }
      return;
    case LossType::kPseudoHuber: {
      // w^2 = 2 / (1 + q), q = sqrt(1 + s/b^2): exact and cancellation-free.
      const double q = std::sqrt(1.0 + s / b2);
      *w = std::sqrt(2.0 / (1.0 + q));
      // dw/ds = -(1/sqrt 2) (1+q)^(-3/2) dq/ds, dq/ds = 1 / (2 b^2 q).
      *dw_ds = -(*w) / (1.0 + q) / (4.0 * b2 * q);
      return;
    }
    case LossType::kCauchy: {
      const double x = s / b2;
      if (x < 1e-6) {
        // log1p(x)/x = 1 - x/2 + x^2/3 - ...: w = 1 - x/4 + 13 x^2/96, dw/dx = -1/4 + 13 x/48.
        *w = 1.0 - 0.25 * x + (13.0 / 96.0) * x * x;
        *dw_ds = (-0.25 + (13.0 / 48.0) * x) / b2;
      } else {
        const double l = std::log1p(x);
        *w = std::sqrt(l / x);
        // d(l/x)/dx = (x/(1+x) - l) / x^2; dw/ds = that / (2 w b^2).
        *dw_ds = (x / (1.0 + x) - l) / (x * x) / (2.0 * *w * b2);
      }
      return;
    }
  }
}

void RobustKernel::Robustify(int k,
                             double* residual,
                             int num_jacobians,
                             double* const* jacobians,
                             const int* cols,
                             Robustification how) const {
  if (type == LossType::kNone) return;
  if (how == Robustification::kIrls) {
    // sqrt(rho'(s)) per block or per component; rho' in (0, 1] for every kernel here.
    auto scale_rows = [&](int row_begin, int row_end, double f) {
      for (int i = row_begin; i < row_end; ++i) residual[i] *= f;
      if (jacobians == nullptr) return;
      for (int j = 0; j < num_jacobians; ++j) {
        if (jacobians[j] == nullptr) continue;
        for (int i = row_begin; i < row_end; ++i) {
          for (int col = 0; col < cols[j]; ++col) jacobians[j][i * cols[j] + col] *= f;
        }
      }
    };
    double rho[3];
    if (mode == KernelMode::kPerBlock) {
      double s = 0.0;
      for (int i = 0; i < k; ++i) s += residual[i] * residual[i];
      Evaluate(s, rho);
      scale_rows(0, k, std::sqrt(rho[1]));
    } else {
      for (int i = 0; i < k; ++i) {
        Evaluate(residual[i] * residual[i], rho);
        scale_rows(i, i + 1, std::sqrt(rho[1]));
      }
    }
    return;
  }
  if (mode == KernelMode::kPerBlock) {
    double s = 0.0;
    for (int i = 0; i < k; ++i) s += residual[i] * residual[i];
    double w, dw_ds;
    Weight(s, &w, &dw_ds);
    // d(w r)/dx = w J + 2 (dw/ds) r (r^T J).
    const double c = 2.0 * dw_ds;
    if (jacobians != nullptr) {
      for (int j = 0; j < num_jacobians; ++j) {
        double* J = jacobians[j];
        if (J == nullptr) continue;
        const int n = cols[j];
        for (int col = 0; col < n; ++col) {
          double rtj = 0.0;
          for (int i = 0; i < k; ++i) rtj += residual[i] * J[i * n + col];
          for (int i = 0; i < k; ++i) J[i * n + col] = w * J[i * n + col] + c * residual[i] * rtj;
        }
      }
    }
    for (int i = 0; i < k; ++i) residual[i] *= w;
    return;
  }
  for (int i = 0; i < k; ++i) {
    const double s = residual[i] * residual[i];
    double w, dw_ds;
    Weight(s, &w, &dw_ds);
    const double row_scale = w + 2.0 * dw_ds * s;
    if (jacobians != nullptr) {
      for (int j = 0; j < num_jacobians; ++j) {
        double* J = jacobians[j];
        if (J == nullptr) continue;
        for (int col = 0; col < cols[j]; ++col) J[i * cols[j] + col] *= row_scale;
      }
    }
    residual[i] *= w;
  }
}

double RobustKernel::ObjectiveOf(int k, const double* residual) const {
  if (mode == KernelMode::kPerBlock || type == LossType::kNone) {
    double s = 0.0;
    for (int i = 0; i < k; ++i) s += residual[i] * residual[i];
    return Rho(s);
  }
  double sum = 0.0;
  for (int i = 0; i < k; ++i) sum += Rho(residual[i] * residual[i]);
  return sum;
}

Status RobustKernel::Validate() const {
  if (type != LossType::kNone && !(scale > 0.0 && std::isfinite(scale))) {
    std::ostringstream os;
    os << "RobustKernel::scale = " << scale << ": must be finite and > 0";
    return Status::InvalidArgument(os.str());
  }
  return Status::Ok();
}

const char* LossTypeName(LossType type) {
  switch (type) {
    case LossType::kNone: return "none";
    case LossType::kHuber: return "huber";
    case LossType::kPseudoHuber: return "pseudo-huber";
    case LossType::kCauchy: return "cauchy";
  }
  return "unknown";
}

Result<LossType> ParseLossType(const std::string& name) {
  if (name == "none") return LossType::kNone;
  if (name == "huber") return LossType::kHuber;
  if (name == "pseudo-huber") return LossType::kPseudoHuber;
  if (name == "cauchy") return LossType::kCauchy;
  return Status::InvalidArgument("unknown loss '" + name + "': expected none, huber, pseudo-huber or cauchy");
}

const char* RobustificationName(Robustification how) {
  return how == Robustification::kSqrtCost ? "sqrt-cost" : "irls";
}

Result<Robustification> ParseRobustification(const std::string& name) {
  if (name == "sqrt-cost") return Robustification::kSqrtCost;
  if (name == "irls") return Robustification::kIrls;
  return Status::InvalidArgument("unknown robustification '" + name + "': expected sqrt-cost or irls");
}

}  // namespace rise
