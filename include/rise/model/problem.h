// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_MODEL_PROBLEM_H_
#define RISE_MODEL_PROBLEM_H_

#include <memory>
#include <string>
#include <vector>

#include "rise/model/factor.h"
#include "rise/model/robust_kernel.h"

namespace rise {

// The update rule x [+] delta of a variable block.
enum class Manifold {
  kEuclidean,  // x + delta, any dimension (3-D points).
  kBalCamera,  // 9: angle-axis updated as Exp(dw) * R, then t, f, k1, k2 additively.
  kSe3,        // 6: (w, t) with (R, t) <- Exp(dw, dt) * (R, t); tangent rotation first (rise/core/se3.h).
};

// What a variable is, for messages ("camera 12", "point 803"), for solvers
// that eliminate points first (Schur complement), and for incremental
// thresholds per kind. kIntrinsics: a camera's intrinsics shared by all of
// its views, so that every observation of that camera depends on it.
enum class VariableRole { kCamera, kPoint, kPose, kOther, kIntrinsics };
inline constexpr int kNumVariableRoles = 5;
static_assert(static_cast<int>(VariableRole::kIntrinsics) + 1 == kNumVariableRoles, "a role was added");
// "camera" | "point" | "pose" | "other" | "intrinsics" (reports, Python).
const char* VariableRoleName(VariableRole role);

// Variables (parameter blocks with an update rule, optionally held constant)
// and factors (each with its robust kernel). Both can be added at any time;
// ids are dense and stable, so incremental solvers can grow with the problem.
class Problem {
 public:
  Problem() = default;
  Problem(const Problem&) = delete;
  Problem& operator=(const Problem&) = delete;
  Problem(Problem&&) = default;
  Problem& operator=(Problem&&) = default;

  // Adds a variable initialised to values[0..dim). Returns its id.
  int AddVariable(Manifold manifold, VariableRole role, const double* values, int dim);
  // Adds a factor over existing variables (a bad id is a bug: RISE_CHECK). Returns its id.
  int AddFactor(std::unique_ptr<Factor> factor, const RobustKernel& kernel = RobustKernel());

  // Takes factor i out of the objective for good (ISAM2's removeFactorIndices):
  // ids stay stable, its residual and Jacobian read as zero, and its variables
  // no longer list it. Removing it again changes nothing.
  void RemoveFactor(int i);
  bool IsRemoved(int i) const { return factors_[i].removed; }
  // Every factor of the variable was removed (it is held, not unobserved).
  bool LostAllFactors(int variable) const {
    return variables_[variable].factors.empty() && variables_[variable].removed_factors > 0;
  }
  int num_removed_factors() const { return num_removed_; }

  void SetConstant(int variable, bool constant);
  bool IsConstant(int variable) const { return variables_[variable].constant; }

  int num_variables() const { return static_cast<int>(variables_.size()); }
  int num_factors() const { return static_cast<int>(factors_.size()); }
  int dim(int variable) const { return variables_[variable].dim; }
  Manifold manifold(int variable) const { return variables_[variable].manifold; }
  VariableRole role(int variable) const { return variables_[variable].role; }
  const Factor& factor(int i) const { return *factors_[i].factor; }
  const RobustKernel& kernel(int i) const { return factors_[i].kernel; }
  void set_kernel(int i, const RobustKernel& kernel) { factors_[i].kernel = kernel; }
  // Factors touching each variable, in the order they were added.
  const std::vector<int>& factors_of(int variable) const { return variables_[variable].factors; }
  // factor(i).variables() read from one array for every factor: a loop over
  // many factors' variables reads no Factor object (each its own
  // allocation), which is what incremental solvers' planning does.
  struct VariableIds {
    const int* first;
    const int* last;
    const int* begin() const { return first; }
    const int* end() const { return last; }
    int size() const { return static_cast<int>(last - first); }
  };
  VariableIds factor_variables(int i) const {
    return {factor_variables_.data() + factor_variables_start_[i],
            factor_variables_.data() + factor_variables_start_[i + 1]};
  }
  // "camera 3", "point 17", "pose 4" (index among variables of the same role).
  std::string VariableName(int variable) const;
  // "factor 12 (camera 3, point 17)": how errors name a factor to the user.
  std::string FactorDescription(int factor) const;

  const double* values(int variable) const { return &parameters_[variables_[variable].offset]; }
  double* mutable_values(int variable) { return &parameters_[variables_[variable].offset]; }
  // All parameter blocks, concatenated in id order (the snapshot used to revert).
  const std::vector<double>& parameters() const { return parameters_; }
  void set_parameters(const std::vector<double>& p);
  int parameter_offset(int variable) const { return variables_[variable].offset; }

  // out = x [+] delta for one block of the given manifold (out may alias x).
  static void Plus(Manifold manifold, int dim, const double* x, const double* delta, double* out);

  // Robustified residual of factor i at `parameters` (a full snapshot, or
  // this->parameters() when null) and, if jacobians != nullptr, its Jacobian
  // blocks; jacobians[j] is skipped when null or variable j is constant.
  // Returns false when the residual is undefined or not finite, or a
  // requested Jacobian block is not finite. A non-null `objective` gets
  // FactorObjective's C from the same evaluation (no second one).
  bool Linearize(int i,
                 double* residual,
                 double* const* jacobians,
                 const double* parameters = nullptr,
                 Robustification how = Robustification::kSqrtCost,
                 double* objective = nullptr) const;

  // objective = sum_i C(|r_i|) (the paper's S); +infinity if any residual is
  // undefined or not finite. Parallel over factors, deterministic.
  double Objective(int num_threads = 1, const double* parameters = nullptr) const;
  // C of factor i alone (+infinity where undefined): what incremental solvers cache.
  double FactorObjective(int i, const double* parameters = nullptr) const;
  double Cost(int num_threads = 1, const double* parameters = nullptr) const { return 0.5 * Objective(num_threads, parameters); }

 private:
  struct Variable {
    Manifold manifold;
    VariableRole role;
    int dim;
    int offset;
    int role_index;
    bool constant = false;
    std::vector<int> factors;
    int removed_factors = 0;
  };
  struct FactorEntry {
    std::unique_ptr<Factor> factor;
    RobustKernel kernel;
    bool removed = false;
  };
  std::vector<Variable> variables_;
  std::vector<FactorEntry> factors_;
  std::vector<int> factor_variables_;             // every factor's variables, in id order.
  std::vector<int> factor_variables_start_{0};  // factor i's are [start[i], start[i + 1]).
  std::vector<double> parameters_;
  int role_counts_[kNumVariableRoles] = {};
  int num_removed_ = 0;
};

}  // namespace rise

#endif  // RISE_MODEL_PROBLEM_H_
