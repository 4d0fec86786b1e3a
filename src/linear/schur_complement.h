// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_SRC_LINEAR_SCHUR_COMPLEMENT_H_
#define RISE_SRC_LINEAR_SCHUR_COMPLEMENT_H_

#include <memory>
#include <vector>

#include "rise/linear/linear_solver.h"

namespace rise::internal {

class CholmodCholesky;

// (J^T J + D) x = -J^T r by eliminating the points: S = A - B C^-1 B^T on the
// reduced variables (the reduced camera system), S x_c = b_c - B C^-1 b_e, then
// x_e = C^-1 (b_e - B^T x_c). C is block diagonal (one 3x3 block per point).
// S and the right-hand side are accumulated in per-thread buffers over a fixed
// split of factors and points, then summed in thread order (deterministic).
class SchurComplementSolver final : public LinearSolver {
 public:
  SchurComplementSolver(const Problem& problem, const ParameterLayout& layout, const LinearSolverOptions& options);
  ~SchurComplementSolver() override;
  Status Solve(const BlockJacobian& jacobian, const Eigen::VectorXd& D, Eigen::VectorXd* x) override;
  std::string name() const override { return "schur"; }

 private:
  template <int K, int RD, int ED>
  Status Accumulate(const BlockJacobian& J, const Eigen::VectorXd& D);
  template <int K, int RD, int ED>
  void BackSubstitute(const BlockJacobian& J, const Eigen::VectorXd& x_c, Eigen::VectorXd* x);
  int BlockId(int row, int col) const;
  Status FactorAndSolveReduced(Eigen::VectorXd* x_c);

  const Problem* problem_;
  const ParameterLayout* layout_;
  LinearSolverOptions options_;
  bool fixed_ba_sizes_ = false;  // every factor 2 rows, reduced blocks 9, eliminated 3.

  // Upper-triangular block structure of S over reduced variable indices.
  std::vector<int> block_row_, block_col_, block_value_;
  std::vector<std::vector<std::pair<int, int>>> row_blocks_;  // per row: (col, block id), sorted.
  int num_values_ = 0;
  // Per factor: block ids of its reduced slot pairs (a <= b in slot order).
  std::vector<int> factor_pair_begin_, factor_pair_block_;
  // Per eliminated variable: its (factor, slot) entries on reduced variables.
  std::vector<int> entry_begin_, entry_factor_, entry_slot_, entry_reduced_;
  std::vector<int> point_factor_begin_, point_factor_, point_factor_slot_;  // factors touching each point.
  std::vector<int> pair_begin_, pair_block_;  // per point: block id per entry pair (a <= b).

  // Numeric state of the last Solve.
  std::vector<double> values_;              // S, upper blocks, row-major.
  Eigen::VectorXd rhs_c_, rhs_e_;           // b_c - B C^-1 b_e; b_e.
  std::vector<double> c_inv_;               // C_e^-1 per point.
  std::vector<double> w_;                   // W = J_c^T J_e per entry.
  std::vector<std::vector<double>> thread_values_;
  std::vector<Eigen::VectorXd> thread_rhs_;

  // Scalar CSC of S (upper) for CHOLMOD, and where each entry comes from.
  std::vector<int> csc_source_;
  std::unique_ptr<CholmodCholesky> cholmod_;
  std::vector<double> csc_values_;
};

}  // namespace rise::internal

#endif  // RISE_SRC_LINEAR_SCHUR_COMPLEMENT_H_
