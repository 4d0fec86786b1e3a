// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_LINEAR_LINEAR_SOLVER_H_
#define RISE_LINEAR_LINEAR_SOLVER_H_

#include <memory>
#include <string>

#include <Eigen/Core>

#include "rise/core/status.h"
#include "rise/linear/block_jacobian.h"

namespace rise {

enum class LinearSolverType {
  kSchur,      // Schur complement onto cameras, dense or CHOLMOD Cholesky, point back-substitution.
  kSparseQr,   // SPQR of the stacked [J; sqrt(D)] with COLAMD ordering (the paper's R-factor path).
};

struct LinearSolverOptions {
  LinearSolverType type = LinearSolverType::kSchur;
  // Reduced systems up to this size use dense Cholesky (Eigen); larger ones
  // CHOLMOD supernodal with an AMD ordering computed once per structure.
  int dense_threshold = 1200;
  int num_threads = 1;
};

// Solves the regularized normal equations (J^T J + diag(D)) x = -J^T r for a
// BlockJacobian of fixed structure. The first Solve analyzes the structure;
// later ones reuse it. A system that is not positive definite gives a
// Numerical status naming the variable where the factorization broke down.
class LinearSolver {
 public:
  virtual ~LinearSolver() = default;
  virtual Status Solve(const BlockJacobian& jacobian, const Eigen::VectorXd& D, Eigen::VectorXd* x) = 0;
  virtual std::string name() const = 0;
};

std::unique_ptr<LinearSolver> MakeLinearSolver(const Problem& problem,
                                               const ParameterLayout& layout,
                                               const LinearSolverOptions& options);

const char* LinearSolverTypeName(LinearSolverType type);

}  // namespace rise

#endif  // RISE_LINEAR_LINEAR_SOLVER_H_
