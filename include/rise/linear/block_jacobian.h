// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_LINEAR_BLOCK_JACOBIAN_H_
#define RISE_LINEAR_BLOCK_JACOBIAN_H_

#include <string>
#include <vector>

#include <Eigen/Core>

#include "rise/core/status.h"
#include "rise/model/problem.h"

namespace rise {

// Where each free (non-constant) variable's tangent lives in the step vector.
// Reduced variables (cameras, poses) come first, then eliminated ones (points),
// so a Schur complement solver can split the vector in two.
struct ParameterLayout {
  std::vector<int> offset;           // per Problem variable; -1 when constant.
  std::vector<int> reduced;          // variable ids, in step-vector order.
  std::vector<int> eliminated;       // variable ids, in step-vector order.
  std::vector<int> eliminated_index;  // per Problem variable: index in `eliminated`, or -1.
  std::vector<int> reduced_index;     // per Problem variable: index in `reduced`, or -1.
  int num_reduced_params = 0;
  int num_params = 0;
};

// eliminate_points: free VariableRole::kPoint variables are eliminated when no
// factor touches two of them (always so in BA); otherwise everything is reduced.
ParameterLayout MakeParameterLayout(const Problem& problem, bool eliminate_points);

// The whitened, robustified Jacobian J and residual r of every factor at one
// linearization point, stored as dense row blocks (residual_dim x tangent_dim,
// row-major) per (factor, free variable). Structure is fixed at construction;
// Evaluate refills the values. Products are parallel and deterministic for a
// given thread count.
class BlockJacobian {
 public:
  BlockJacobian(const Problem& problem, const ParameterLayout& layout);

  // Linearizes every factor at the problem's current parameters. Fails, naming
  // the factor and its variables, where a residual is undefined or non-finite.
  Status Evaluate(const Problem& problem, int num_threads, Robustification how = Robustification::kSqrtCost);

  int num_rows() const { return num_rows_; }
  int num_cols() const { return layout_->num_params; }
  int num_factors() const { return static_cast<int>(row_offset_.size()); }
  const ParameterLayout& layout() const { return *layout_; }
  const Eigen::VectorXd& residuals() const { return residuals_; }

  // Row offset and dimension of factor f; its blocks, one per variable slot:
  // column offset (-1 when the variable is constant) and a pointer to the
  // row-major block (nullptr when constant).
  int row_offset(int f) const { return row_offset_[f]; }
  int residual_dim(int f) const { return residual_dim_[f]; }
  int num_slots(int f) const { return slot_begin_[f + 1] - slot_begin_[f]; }
  int slot_variable(int f, int s) const { return slot_variable_[slot_begin_[f] + s]; }
  int slot_col(int f, int s) const { return slot_col_[slot_begin_[f] + s]; }
  int slot_dim(int f, int s) const { return slot_dim_[slot_begin_[f] + s]; }
  const double* slot_block(int f, int s) const {
    const int o = slot_value_[slot_begin_[f] + s];
    return o < 0 ? nullptr : &values_[o];
  }

  void Multiply(const Eigen::VectorXd& x, Eigen::VectorXd* y, int num_threads) const;           // y = J x
  void TransposeMultiply(const Eigen::VectorXd& y, Eigen::VectorXd* x, int num_threads) const;  // x = J^T y
  // Squared column norms, i.e. diag(J^T J).
  void ColumnSquaredNorms(Eigen::VectorXd* d, int num_threads) const;

 private:
  const ParameterLayout* layout_;
  int num_rows_ = 0;
  std::vector<int> row_offset_, residual_dim_;
  std::vector<int> slot_begin_, slot_variable_, slot_col_, slot_dim_, slot_value_;
  std::vector<double> values_;
  Eigen::VectorXd residuals_;
};

}  // namespace rise

#endif  // RISE_LINEAR_BLOCK_JACOBIAN_H_
