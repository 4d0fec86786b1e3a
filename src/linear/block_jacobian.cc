// SPDX-License-Identifier: BSD-3-Clause
#include "rise/linear/block_jacobian.h"

#include <atomic>

#include "rise/core/check.h"
#include "rise/core/parallel.h"

namespace rise {

ParameterLayout MakeParameterLayout(const Problem& problem, bool eliminate_points) {
  const int n = problem.num_variables();
  ParameterLayout layout;
  layout.offset.assign(n, -1);
  layout.eliminated_index.assign(n, -1);
  layout.reduced_index.assign(n, -1);
  std::vector<char> eliminate(n, 0);
  if (eliminate_points) {
    for (int v = 0; v < n; ++v) {
      eliminate[v] = problem.role(v) == VariableRole::kPoint && !problem.IsConstant(v);
    }
    // A factor over two eliminated variables would couple them; keep both reduced.
    for (int f = 0; f < problem.num_factors(); ++f) {
      int count = 0;
      for (int v : problem.factor(f).variables()) count += eliminate[v];
      if (count > 1) {
        for (int v : problem.factor(f).variables()) eliminate[v] = 0;
      }
    }
  }
  int offset = 0;
  for (int v = 0; v < n; ++v) {
    if (problem.IsConstant(v) || eliminate[v]) continue;
    layout.reduced_index[v] = static_cast<int>(layout.reduced.size());
    layout.reduced.push_back(v);
    layout.offset[v] = offset;
    offset += problem.dim(v);
  }
  layout.num_reduced_params = offset;
  for (int v = 0; v < n; ++v) {
    if (!eliminate[v]) continue;
    layout.eliminated_index[v] = static_cast<int>(layout.eliminated.size());
    layout.eliminated.push_back(v);
    layout.offset[v] = offset;
    offset += problem.dim(v);
  }
  layout.num_params = offset;
  return layout;
}

BlockJacobian::BlockJacobian(const Problem& problem, const ParameterLayout& layout) : layout_(&layout) {
  const int m = problem.num_factors();
  row_offset_.resize(m);
  residual_dim_.resize(m);
  slot_begin_.resize(m + 1);
  int values = 0;
  for (int f = 0; f < m; ++f) {
    const Factor& factor = problem.factor(f);
    row_offset_[f] = num_rows_;
    residual_dim_[f] = factor.residual_dim();
    num_rows_ += factor.residual_dim();
    slot_begin_[f] = static_cast<int>(slot_variable_.size());
    for (int v : factor.variables()) {
      slot_variable_.push_back(v);
      slot_col_.push_back(layout.offset[v]);
      slot_dim_.push_back(problem.dim(v));
      if (layout.offset[v] < 0) {
        slot_value_.push_back(-1);
      } else {
        slot_value_.push_back(values);
        values += factor.residual_dim() * problem.dim(v);
      }
    }
  }
  slot_begin_[m] = static_cast<int>(slot_variable_.size());
  values_.assign(values, 0.0);
  residuals_.setZero(num_rows_);
}

Status BlockJacobian::Evaluate(const Problem& problem, int num_threads, Robustification how) {
  const int m = num_factors();
  std::atomic<int> first_failure(m);
  ParallelFor(m, num_threads, [&](int begin, int end, int) {
    std::vector<double*> jac;
    for (int f = begin; f < end; ++f) {
      jac.clear();
      for (int s = 0; s < num_slots(f); ++s) {
        const int o = slot_value_[slot_begin_[f] + s];
        jac.push_back(o < 0 ? nullptr : &values_[o]);
      }
      if (!problem.Linearize(f, &residuals_[row_offset_[f]], jac.data(), nullptr, how)) {
        int expected = first_failure.load();
        while (f < expected && !first_failure.compare_exchange_weak(expected, f)) {
        }
        return;
      }
    }
  });
  if (first_failure.load() < m) {
    return Status::Numerical(problem.FactorDescription(first_failure.load()) +
                             " has an undefined or non-finite residual or Jacobian at the current estimate");
  }
  return Status::Ok();
}

void BlockJacobian::Multiply(const Eigen::VectorXd& x, Eigen::VectorXd* y, int num_threads) const {
  y->setZero(num_rows_);
  ParallelFor(num_factors(), num_threads, [&](int begin, int end, int) {
    for (int f = begin; f < end; ++f) {
      const int k = residual_dim_[f];
      double* out = y->data() + row_offset_[f];
      for (int s = 0; s < num_slots(f); ++s) {
        const double* J = slot_block(f, s);
        if (J == nullptr) continue;
        const int d = slot_dim(f, s);
        const double* xs = x.data() + slot_col(f, s);
        for (int i = 0; i < k; ++i) {
          double acc = 0.0;
          for (int j = 0; j < d; ++j) acc += J[i * d + j] * xs[j];
          out[i] += acc;
        }
      }
    }
  });
}

void BlockJacobian::TransposeMultiply(const Eigen::VectorXd& y, Eigen::VectorXd* x, int num_threads) const {
  const int n = num_cols();
  const int chunks = NumChunks(num_factors(), num_threads);
  std::vector<Eigen::VectorXd> partial(chunks);
  ParallelFor(num_factors(), num_threads, [&](int begin, int end, int thread) {
    Eigen::VectorXd& acc = partial[thread];
    acc.setZero(n);
    for (int f = begin; f < end; ++f) {
      const int k = residual_dim_[f];
      const double* yf = y.data() + row_offset_[f];
      for (int s = 0; s < num_slots(f); ++s) {
        const double* J = slot_block(f, s);
        if (J == nullptr) continue;
        const int d = slot_dim(f, s);
        double* xs = acc.data() + slot_col(f, s);
        for (int i = 0; i < k; ++i) {
          for (int j = 0; j < d; ++j) xs[j] += J[i * d + j] * yf[i];
        }
      }
    }
  });
  x->setZero(n);
  for (const auto& p : partial) {
    if (p.size() == n) *x += p;
  }
}

void BlockJacobian::ColumnSquaredNorms(Eigen::VectorXd* d, int num_threads) const {
  const int n = num_cols();
  const int chunks = NumChunks(num_factors(), num_threads);
  std::vector<Eigen::VectorXd> partial(chunks);
  ParallelFor(num_factors(), num_threads, [&](int begin, int end, int thread) {
    Eigen::VectorXd& acc = partial[thread];
    acc.setZero(n);
    for (int f = begin; f < end; ++f) {
      const int k = residual_dim_[f];
      for (int s = 0; s < num_slots(f); ++s) {
        const double* J = slot_block(f, s);
        if (J == nullptr) continue;
        const int dim = slot_dim(f, s);
        double* out = acc.data() + slot_col(f, s);
        for (int i = 0; i < k; ++i) {
          for (int j = 0; j < dim; ++j) out[j] += J[i * dim + j] * J[i * dim + j];
        }
      }
    }
  });
  d->setZero(n);
  for (const auto& p : partial) {
    if (p.size() == n) *d += p;
  }
}

}  // namespace rise
