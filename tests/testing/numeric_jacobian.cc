// SPDX-License-Identifier: BSD-3-Clause
#include "testing/numeric_jacobian.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <vector>

namespace rise::testing {
namespace {

using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// Fills the Jacobian buffers of constant variables: Linearize must leave them.
constexpr double kConstantSentinel = -8.125e7;

std::string Format(const Eigen::MatrixXd& m) {
  // 12 significant digits: enough to see a relative error of 1e-10.
  const Eigen::IOFormat fmt(12, 0, ", ", "\n", "    [", "]");
  std::ostringstream os;
  os << m.format(fmt);
  return os.str();
}

// Residual of factor i at the snapshot `parameters`: robustified (Linearize) or raw.
bool Residual(const Problem& problem, int i, const double* parameters, bool robustified, Eigen::VectorXd* r) {
  const Factor& f = problem.factor(i);
  r->resize(f.residual_dim());
  if (robustified) return problem.Linearize(i, r->data(), nullptr, parameters);
  std::vector<const double*> values;
  for (int v : f.variables()) values.push_back(parameters + problem.parameter_offset(v));
  return f.Evaluate(values.data(), r->data(), nullptr);
}

}  // namespace

::testing::AssertionResult MatricesNear(const Eigen::MatrixXd& analytic,
                                        const Eigen::MatrixXd& numeric,
                                        double rel_tol,
                                        double abs_tol,
                                        const std::string& what) {
  if (analytic.rows() != numeric.rows() || analytic.cols() != numeric.cols()) {
    return ::testing::AssertionFailure() << what << ": analytic is " << analytic.rows() << "x" << analytic.cols()
                                         << " but numeric is " << numeric.rows() << "x" << numeric.cols();
  }
  int worst_row = -1, worst_col = -1;
  double worst_ratio = 0.0;  // |a - n| / tolerance; > 1 fails.
  for (int r = 0; r < analytic.rows(); ++r) {
    for (int c = 0; c < analytic.cols(); ++c) {
      const double a = analytic(r, c), n = numeric(r, c);
      const double tol = abs_tol + rel_tol * std::max(std::abs(a), std::abs(n));
      const double diff = std::abs(a - n);
      // Written so that NaN fails; a zero tolerance demands equality.
      const double ratio = diff <= tol ? (tol > 0.0 ? diff / tol : 0.0) : std::numeric_limits<double>::infinity();
      if (worst_row < 0 || ratio > worst_ratio) worst_row = r, worst_col = c, worst_ratio = ratio;
    }
  }
  if (worst_row < 0 || worst_ratio <= 1.0) return ::testing::AssertionSuccess();
  const double a = analytic(worst_row, worst_col), n = numeric(worst_row, worst_col);
  return ::testing::AssertionFailure() << what << ": entry (" << worst_row << ", " << worst_col << ") analytic " << a
                                       << " vs numeric " << n << ", |diff| = " << std::abs(a - n)
                                       << " > abs_tol + rel_tol * max = " << abs_tol << " + " << rel_tol << " * "
                                       << std::max(std::abs(a), std::abs(n)) << "\n  analytic:\n"
                                       << Format(analytic) << "\n  numeric:\n"
                                       << Format(numeric) << "\n  analytic - numeric:\n"
                                       << Format(analytic - numeric);
}

Eigen::MatrixXd NumericJacobian(const Problem& problem, int factor, int j, double step, bool robustified) {
  const Factor& f = problem.factor(factor);
  const int v = f.variables()[j];
  const int dim = problem.dim(v);
  const int offset = problem.parameter_offset(v);
  const std::vector<double>& x0 = problem.parameters();
  std::vector<double> p = x0;
  std::vector<double> delta(dim, 0.0);
  Eigen::VectorXd r_plus, r_minus;
  Eigen::MatrixXd J(f.residual_dim(), dim);
  for (int k = 0; k < dim; ++k) {
    delta[k] = step;
    Problem::Plus(problem.manifold(v), dim, x0.data() + offset, delta.data(), p.data() + offset);
    const bool ok_plus = Residual(problem, factor, p.data(), robustified, &r_plus);
    delta[k] = -step;
    Problem::Plus(problem.manifold(v), dim, x0.data() + offset, delta.data(), p.data() + offset);
    const bool ok_minus = Residual(problem, factor, p.data(), robustified, &r_minus);
    delta[k] = 0.0;
    if (!ok_plus || !ok_minus) return Eigen::MatrixXd();
    J.col(k) = (r_plus - r_minus) / (2.0 * step);
  }
  return J;
}

::testing::AssertionResult JacobiansNear(
    const Problem& problem, int factor, double step, double rel_tol, double abs_tol) {
  if (factor < 0 || factor >= problem.num_factors()) {
    return ::testing::AssertionFailure() << "factor " << factor << " out of range [0, " << problem.num_factors() << ")";
  }
  const Factor& f = problem.factor(factor);
  const std::vector<int>& vars = f.variables();
  const int n = static_cast<int>(vars.size());
  const int k = f.residual_dim();
  const RobustKernel& kernel = problem.kernel(factor);
  std::ostringstream header;
  header << "factor " << factor << " (kernel " << LossTypeName(kernel.type) << ", scale " << kernel.scale
         << (kernel.mode == KernelMode::kPerBlock ? ", per block" : ", per component") << ")";

  for (int pass = 0; pass < 2; ++pass) {
    const bool robustified = pass == 0;
    const char* kind = robustified ? "robustified (Problem::Linearize)" : "raw (Factor::Evaluate)";
    // Every block gets a buffer, as a solver passes them. Unwritten entries stay
    // NaN and fail the comparison; Linearize must not write constant blocks.
    std::vector<RowMatrix> blocks(n);
    std::vector<double*> jacobians(n, nullptr);
    for (int j = 0; j < n; ++j) {
      const bool skipped = robustified && problem.IsConstant(vars[j]);
      blocks[j] = RowMatrix::Constant(
          k, problem.dim(vars[j]), skipped ? kConstantSentinel : std::numeric_limits<double>::quiet_NaN());
      jacobians[j] = blocks[j].data();
    }
    Eigen::VectorXd r_with(k), r_without;
    bool ok;
    if (robustified) {
      ok = problem.Linearize(factor, r_with.data(), jacobians.data());
    } else {
      std::vector<const double*> values;
      for (int v : vars) values.push_back(problem.values(v));
      ok = f.Evaluate(values.data(), r_with.data(), jacobians.data());
    }
    if (!ok) return ::testing::AssertionFailure() << header.str() << ": " << kind << " residual is undefined";
    if (!Residual(problem, factor, problem.parameters().data(), robustified, &r_without)) {
      return ::testing::AssertionFailure()
             << header.str() << ": " << kind << " residual undefined when no Jacobian is requested";
    }
    // The same arithmetic either way, up to a few ulp.
    const ::testing::AssertionResult same_residual =
        MatricesNear(r_with, r_without, 1e-13, 1e-300, "residual with vs without Jacobians");
    if (!same_residual) {
      return ::testing::AssertionFailure() << header.str() << ", " << kind << ": " << same_residual.message();
    }

    for (int j = 0; j < n; ++j) {
      if (robustified && problem.IsConstant(vars[j])) {
        if ((blocks[j].array() != kConstantSentinel).any()) {
          return ::testing::AssertionFailure() << header.str() << ": Problem::Linearize wrote the Jacobian block " << j
                                               << " of constant " << problem.VariableName(vars[j]);
        }
        continue;
      }
      const Eigen::MatrixXd numeric = NumericJacobian(problem, factor, j, step, robustified);
      std::ostringstream what;
      what << header.str() << ", " << kind << " Jacobian block " << j << " (" << problem.VariableName(vars[j])
           << ", step " << step << ")";
      if (numeric.size() == 0) {
        return ::testing::AssertionFailure() << what.str() << ": residual undefined at x [+] -/+ step";
      }
      const ::testing::AssertionResult near = MatricesNear(blocks[j], numeric, rel_tol, abs_tol, what.str());
      if (!near) return near;
    }
  }
  return ::testing::AssertionSuccess();
}

}  // namespace rise::testing
