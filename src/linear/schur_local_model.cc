// SPDX-License-Identifier: BSD-3-Clause
// SchurSquareRootFactor's local model: the step on a few cameras and the
// points they see, every other variable held, read from S and the point
// blocks without the root's Cholesky factor. What it costs depends on the
// variables it frees, not on the map.
#include <algorithm>

#include <Eigen/Cholesky>

#include "rise/core/check.h"
#include "rise/core/parallel.h"
#include "rise/linear/schur_square_root_factor.h"

namespace rise {
namespace {

// Points a pass asks for ahead of the one it reads (2-16 measured alike).
constexpr int kPrefetchAhead = 4;

}  // namespace

void SchurSquareRootFactor::AddSRowsTimes(int a, const double* v, double* out) const {
  const BlockRow& row = rows_of_[a];
  // Columns up to a's last are its block row; a diagonal block holds both
  // triangles (every update of it is symmetric).
  const double* p = S_.data() + row.offset;
  const int last = row.root_col + row.dim;
  for (int j = 0; j < last; ++j, p += row.dim) {
    for (int x = 0; x < row.dim; ++x) out[x] += p[x] * v[j];
  }
  // Later columns: the blocks (b, a) of later block rows, transposed.
  for (std::size_t b = a + 1; b < rows_of_.size(); ++b) {
    const BlockRow& rb = rows_of_[b];
    const double* block = S_.data() + rb.offset + static_cast<std::size_t>(row.root_col) * rb.dim;
    const double* vb = v + rb.root_col;
    for (int x = 0; x < row.dim; ++x) {
      const double* c = block + static_cast<std::size_t>(x) * rb.dim;
      double s = 0.0;
      for (int y = 0; y < rb.dim; ++y) s += c[y] * vb[y];
      out[x] += s;
    }
  }
}

// With R = [R_pp R_pc; 0 R_cc], R_cc^T R_cc = S + D_c and R_cc^T d_c = -g_c - w,
// the model's rows that a step on local cameras L and their points P changes
// are P's point rows and the root's. For s on L and P:
//   (R^T e)_p = R_pp^T e_p,
//   (R^T e)_c = sum_p R_pc^T e_p + (-g_c - w_c - ((S + D) h0)_c),
// and the minimizer of |e - R s|^2 solves (S + D)_LL s_L = -g_L - w_L -
// ((S + D) h0)_L (the point rows are zeroed by s_p = R_pp^-1 (e_p - R_pc s_L)).
Status SchurSquareRootFactor::BuildLocalModel(const std::vector<int>& roots,
                                              const std::vector<int>& points,
                                              const Eigen::VectorXd& h0,
                                              LocalModel* m) const {
  RISE_CHECK(factored_) << "BuildLocalModel before Factorize";
  RISE_CHECK(h0.size() == n_cols_) << "h0 has " << h0.size() << " entries, the factor " << n_cols_ << " columns";
  m->variables.clear();
  m->offset.clear();
  m->local_of_root_col.assign(n_root_, -1);
  int size = 0;
  for (int v : roots) {
    RISE_CHECK(v >= 0 && v < num_variables() && vars_[v].point < 0) << "variable " << v << " is not a root variable";
    const Variable& rv = vars_[v];
    RISE_CHECK(m->local_of_root_col[rv.root_col] < 0) << "root variable " << v << " given twice";
    m->variables.push_back(v);
    m->offset.push_back(size);
    for (int x = 0; x < rv.dim; ++x) m->local_of_root_col[rv.root_col + x] = size + x;
    size += rv.dim;
  }
  const int nc = size;
  m->root_size = nc;
  m->num_roots = static_cast<int>(roots.size());
  for (int v : points) {
    RISE_CHECK(v >= 0 && v < num_variables() && vars_[v].point >= 0) << "variable " << v << " is not eliminated";
    m->variables.push_back(v);
    m->offset.push_back(size);
    size += vars_[v].dim;
  }
  m->b.setZero(size);
  m->h_gn.setZero(size);
  m->e_points.setZero(size - nc);

  // h0 on the root, in root order.
  Eigen::VectorXd h0r(n_root_);
  for (int var : root_vars_) {
    const Variable& rv = vars_[var];
    h0r.segment(rv.root_col, rv.dim) = h0.segment(rv.col, rv.dim);
  }
  // The root rows: (S + D)_LL, and c0 = -g_L - w_L - ((S + D) h0)_L.
  std::vector<int> root_cols(nc);
  std::vector<double> D(nc);
  for (size_t k = 0; k < roots.size(); ++k) {
    const Variable& rv = vars_[roots[k]];
    for (int x = 0; x < rv.dim; ++x) {
      root_cols[m->offset[k] + x] = rv.root_col + x;
      D[m->offset[k] + x] = options_.regularization * diag_[rv.col + x] + root_damping_;
    }
  }
  m->root.resize(nc, nc);
  for (int i = 0; i < nc; ++i) {
    for (int j = 0; j <= i; ++j) m->root(i, j) = SAt(root_cols[i], root_cols[j]);
    m->root(i, i) += D[i];
  }
  Eigen::VectorXd c0 = Eigen::VectorXd::Zero(nc);
  for (size_t k = 0; k < roots.size(); ++k) {
    const Variable& rv = vars_[roots[k]];
    double* c = c0.data() + m->offset[k];
    AddSRowsTimes(rv.root, h0r.data(), c);  // (S h0)_L
    for (int x = 0; x < rv.dim; ++x) {
      const int i = m->offset[k] + x;
      c[x] = -w_[rv.root_col + x] - c[x] - D[i] * h0r[rv.root_col + x] - g_[rv.col + x];
    }
  }
  m->b.head(nc) = c0;
  // The root part of the Gauss-Newton step needs no point: c0 holds them.
  Eigen::LLT<Eigen::MatrixXd> llt(m->root);
  if (llt.info() != Eigen::Success) {
    return Status::Numerical("the reduced camera system is not positive definite on the local cameras");
  }
  m->h_gn.head(nc) = llt.solve(c0);

  // One pass over the points, in parallel: e_p = d_p - R_pp h0_p - R_pc h0_c,
  // b_p = R_pp^T e_p, the point's Gauss-Newton step R_pp^-1 (e_p - R_pc s_L),
  // and (in each chunk's own vector) R_pc^T e_p on the local root columns.
  const int np = static_cast<int>(points.size());
  m->ref_begin.resize(np + 1);
  int refs_total = 0;
  for (int k = 0; k < np; ++k) {
    m->ref_begin[k] = refs_total;
    refs_total += points_[vars_[points[k]].point].num_roots;
  }
  m->ref_begin[np] = refs_total;
  m->ref_count.assign(np, 0);
  m->local_refs.resize(refs_total);
  const int chunks = std::max(1, NumChunks(np, options_.num_threads));
  std::vector<Eigen::VectorXd> root_part(chunks, Eigen::VectorXd::Zero(nc));
  const double* sL = m->h_gn.data();
  ParallelFor(np, options_.num_threads, [&](int begin, int end, int chunk) {
    Eigen::VectorXd& bc = root_part[chunk];
    for (int k = begin; k < end; ++k) {
      if (k + kPrefetchAhead < end) Prefetch(points_[vars_[points[k + kPrefetchAhead]].point]);
      const Point& P = points_[vars_[points[k]].point];
      if (!P.in_root) continue;  // no rows yet: nothing of the model reads it.
      const int dim = P.dim;
      const int stride = dim + P.width;
      const double* B = BlockOf(P);
      const RootRef* refs = RefsOf(P);
      const double* x0 = h0.data() + vars_[P.var].col;
      const int at = m->offset[roots.size() + k];
      double* e = m->e_points.data() + (at - nc);
      int* local_refs = m->local_refs.data() + m->ref_begin[k];
      int num_local = 0;
      for (int a = 0; a < P.num_roots; ++a) {
        if (m->local_of_root_col[refs[a].root_col] >= 0) local_refs[num_local++] = a;
      }
      m->ref_count[k] = num_local;
      double rhs[kMaxPointDim];
      for (int i = 0; i < dim; ++i) {
        const double* row = B + i * stride;
        double s = B[dim * stride + i];
        for (int j = i; j < dim; ++j) s -= row[j] * x0[j];
        for (int a = 0; a < P.num_roots; ++a) {
          const double* r = row + dim + refs[a].offset;
          const double* h = h0r.data() + refs[a].root_col;
          for (int y = 0; y < refs[a].dim; ++y) s -= r[y] * h[y];
        }
        double local_part = 0.0;
        for (int l = 0; l < num_local; ++l) {
          const RootRef& ref = refs[local_refs[l]];
          const double* r = row + dim + ref.offset;
          const int local = m->local_of_root_col[ref.root_col];
          for (int y = 0; y < ref.dim; ++y) local_part += r[y] * sL[local + y];
        }
        e[i] = s;
        rhs[i] = s - local_part;
      }
      double* bp = m->b.data() + at;
      for (int i = 0; i < dim; ++i) {
        const double* row = B + i * stride;
        for (int j = i; j < dim; ++j) bp[j] += row[j] * e[i];
        for (int l = 0; l < num_local; ++l) {
          const RootRef& ref = refs[local_refs[l]];
          const int local = m->local_of_root_col[ref.root_col];
          const double* r = row + dim + ref.offset;
          for (int y = 0; y < ref.dim; ++y) bc[local + y] += r[y] * e[i];
        }
      }
      double* x = m->h_gn.data() + at;
      for (int i = dim - 1; i >= 0; --i) {
        const double* row = B + i * stride;
        double s = rhs[i];
        for (int j = i + 1; j < dim; ++j) s -= row[j] * x[j];
        x[i] = s / row[i];
      }
    }
  });
  for (const Eigen::VectorXd& part : root_part) m->b.head(nc) += part;
  return Status::Ok();
}

double SchurSquareRootFactor::LocalSquaredNorm(const LocalModel& m, const Eigen::VectorXd& s) const {
  const int nc = m.root_size;
  RISE_CHECK(s.size() == m.b.size()) << "a local vector of " << s.size() << " entries, the model has " << m.b.size();
  const Eigen::VectorXd sc = s.head(nc);
  const int first = m.num_roots;
  const int np = static_cast<int>(m.variables.size()) - first;
  std::vector<double> part(std::max(1, NumChunks(np, options_.num_threads)), 0.0);
  ParallelFor(np, options_.num_threads, [&](int begin, int end, int chunk) {
    double sum = 0.0;
    for (int k = first + begin; k < first + end; ++k) {
      if (k + kPrefetchAhead < first + end) Prefetch(points_[vars_[m.variables[k + kPrefetchAhead]].point]);
      const Variable& v = vars_[m.variables[k]];
      const Point& P = points_[v.point];
      if (!P.in_root) continue;
      const int dim = P.dim;
      const int stride = dim + P.width;
      const double* B = BlockOf(P);
      const RootRef* refs = RefsOf(P);
      const double* x = s.data() + m.offset[k];
      const int* local_refs = m.local_refs.data() + m.ref_begin[k - first];
      const int num_local = m.ref_count[k - first];
      for (int i = 0; i < dim; ++i) {
        const double* row = B + i * stride;
        double t = 0.0;
        for (int j = i; j < dim; ++j) t += row[j] * x[j];
        for (int l = 0; l < num_local; ++l) {
          const RootRef& ref = refs[local_refs[l]];
          const int local = m.local_of_root_col[ref.root_col];
          const double* r = row + dim + ref.offset;
          for (int y = 0; y < ref.dim; ++y) t += r[y] * s[local + y];
        }
        sum += t * t;
      }
    }
    part[chunk] = sum;
  });
  double sum = sc.dot(m.root.selfadjointView<Eigen::Lower>() * sc);
  for (double x : part) sum += x;
  return sum;
}

}  // namespace rise
