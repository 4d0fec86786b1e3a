// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_MODEL_ROBUST_KERNEL_H_
#define RISE_MODEL_ROBUST_KERNEL_H_

#include <string>

#include "rise/core/status.h"

namespace rise {

enum class LossType { kNone, kHuber, kPseudoHuber, kCauchy };

// Whether C applies to the whole whitened residual block, C(|r|) (BA default,
// as Ceres does), or to each whitened scalar component, sum_k C(|r_k|) (the
// paper's pose-graph experiments).
enum class KernelMode { kPerBlock, kPerComponent };

// How a kernel enters a least-squares linearization (both give the exact
// gradient rho' J^T r of the robust objective; they differ in the Hessian model):
//   kSqrtCost  r~ = w r with w = sqrt(rho(s)/s) and its exact Jacobian, so that
//              |r~|^2 = C(|r|) exactly (DESIGN.md). Its Gauss-Newton Hessian
//              weights J^T J by rho/s >= rho', which for pseudo-Huber outliers is
//              up to 2x too stiff: steps come out short and BA converges linearly.
//   kIrls      r~ = sqrt(rho') r, J~ = sqrt(rho') J (iteratively reweighted least
//              squares; what Ceres's corrector does for concave kernels). Hessian
//              rho' J^T J; |r~|^2 != C, so solvers evaluate C itself for rho.
enum class Robustification { kSqrtCost, kIrls };

// Robust cost C(d) of a whitened residual norm d = |r|, written as rho(s) with
// s = d^2 (Ceres's LossFunction convention, so Ceres costs compare directly):
//   none          rho(s) = s
//   huber         rho(s) = s                          for s <= b^2
//                        = 2 b sqrt(s) - b^2          otherwise
//   pseudo-huber  rho(s) = 2 b^2 (sqrt(1 + s/b^2) - 1)  (Ceres SoftLOneLoss(b))
//   cauchy        rho(s) = b^2 log(1 + s/b^2)           (Ceres CauchyLoss(b))
// objective = sum_i rho(|r_i|^2); cost = objective / 2 (Ceres's cost).
struct RobustKernel {
  LossType type = LossType::kNone;
  double scale = 1.0;  // b: whitened units (pixels for unit-information reprojection).
  KernelMode mode = KernelMode::kPerBlock;

  // rho(s), rho'(s), rho''(s); s >= 0.
  void Evaluate(double s, double rho[3]) const;
  double Rho(double s) const;

  // w(s) = sqrt(rho(s) / s) (w(0) = 1) and dw/ds, computed without
  // cancellation for all s, including s -> 0. Rescaling r by w makes
  // |w r|^2 = rho(|r|^2) exactly (DESIGN.md, "Robustification").
  void Weight(double s, double* w, double* dw_ds) const;

  // Replaces r (dim k) by its rescaled version and each row-major k x cols[j]
  // Jacobian by the exact Jacobian of the rescaled residual (chain rule through
  // the kernel). Null Jacobian pointers are skipped. Respects `mode`.
  void Robustify(int k,
                 double* residual,
                 int num_jacobians,
                 double* const* jacobians,
                 const int* cols,
                 Robustification how = Robustification::kSqrtCost) const;

  // Sum of rho over the block (kPerBlock) or its components (kPerComponent).
  double ObjectiveOf(int k, const double* residual) const;

  // OK, or names the field and the rule: "RobustKernel::scale = -1: must be > 0".
  Status Validate() const;
};

// "none", "huber", "pseudo-huber", "cauchy" and back; unknown names are an error.
const char* LossTypeName(LossType type);
Result<LossType> ParseLossType(const std::string& name);
// "sqrt-cost", "irls" and back; unknown names are an error.
const char* RobustificationName(Robustification how);
Result<Robustification> ParseRobustification(const std::string& name);

}  // namespace rise

#endif  // RISE_MODEL_ROBUST_KERNEL_H_
