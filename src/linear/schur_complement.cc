// SPDX-License-Identifier: BSD-3-Clause
#include "schur_complement.h"

#include <algorithm>
#include <atomic>
#include <sstream>
#include <unordered_map>

#include <Eigen/Cholesky>

#include "cholmod_cholesky.h"
#include "rise/core/check.h"
#include "rise/core/parallel.h"

namespace rise::internal {
namespace {

template <int R, int C>
using RowMap = Eigen::Map<Eigen::Matrix<double, R, C, (C == 1 && R != 1) ? Eigen::ColMajor : Eigen::RowMajor>>;
template <int R, int C>
using ConstRowMap =
    Eigen::Map<const Eigen::Matrix<double, R, C, (C == 1 && R != 1) ? Eigen::ColMajor : Eigen::RowMajor>>;

// Adds M (rows of variable a, cols of variable b) into the upper block that
// stores the pair, transposing when a's reduced index is the larger one; the
// diagonal case of two distinct slots adds both orientations.
template <typename Mat, typename Block>
void AddOriented(const Mat& M, bool transpose, bool symmetrize, Block* block) {
  if (symmetrize) {
    *block += M + M.transpose();
  } else if (transpose) {
    *block += M.transpose();
  } else {
    *block += M;
  }
}

// Relative pivot below which a point's 3x3 block counts as singular: rounding
// in a rank-2 block leaves pivots near 1e-16 of its scale; real points, even
// with a small triangulation angle, stay many orders above (and the default
// GN regularization alone lifts every pivot to >= 1e-8 of the scale).
constexpr double kSingularPivot = 1e-12;

}  // namespace

SchurComplementSolver::SchurComplementSolver(const Problem& problem,
                                             const ParameterLayout& layout,
                                             const LinearSolverOptions& options)
    : problem_(&problem), layout_(&layout), options_(options) {
  const int nr = static_cast<int>(layout.reduced.size());
  const int ne = static_cast<int>(layout.eliminated.size());
  row_blocks_.resize(nr);
  std::unordered_map<long long, int> index;
  auto block = [&](int r, int c) {
    if (r > c) std::swap(r, c);
    const long long key = static_cast<long long>(r) * nr + c;
    auto it = index.find(key);
    if (it != index.end()) return it->second;
    const int id = static_cast<int>(block_row_.size());
    index.emplace(key, id);
    block_row_.push_back(r);
    block_col_.push_back(c);
    block_value_.push_back(num_values_);
    num_values_ += problem.dim(layout.reduced[r]) * problem.dim(layout.reduced[c]);
    row_blocks_[r].emplace_back(c, id);
    return id;
  };
  for (int r = 0; r < nr; ++r) block(r, r);  // D keeps every diagonal block present.

  fixed_ba_sizes_ = true;
  const int m = problem.num_factors();
  factor_pair_begin_.resize(m + 1);
  for (int f = 0; f < m; ++f) {
    factor_pair_begin_[f] = static_cast<int>(factor_pair_block_.size());
    const std::vector<int>& vars = problem.factor(f).variables();
    if (problem.factor(f).residual_dim() != 2) fixed_ba_sizes_ = false;
    for (size_t a = 0; a < vars.size(); ++a) {
      const int ra = layout.reduced_index[vars[a]];
      if (ra < 0) continue;
      if (problem.dim(vars[a]) != 9) fixed_ba_sizes_ = false;
      for (size_t b = a; b < vars.size(); ++b) {
        const int rb = layout.reduced_index[vars[b]];
        if (rb >= 0) factor_pair_block_.push_back(block(ra, rb));
      }
    }
  }
  factor_pair_begin_[m] = static_cast<int>(factor_pair_block_.size());

  entry_begin_.resize(ne + 1);
  point_factor_begin_.resize(ne + 1);
  pair_begin_.resize(ne + 1);
  for (int e = 0; e < ne; ++e) {
    const int v = layout.eliminated[e];
    if (problem.dim(v) != 3) fixed_ba_sizes_ = false;
    entry_begin_[e] = static_cast<int>(entry_factor_.size());
    point_factor_begin_[e] = static_cast<int>(point_factor_.size());
    for (int f : problem.factors_of(v)) {
      const std::vector<int>& vars = problem.factor(f).variables();
      for (size_t s = 0; s < vars.size(); ++s) {
        if (vars[s] == v) {
          point_factor_.push_back(f);
          point_factor_slot_.push_back(static_cast<int>(s));
        }
      }
      for (size_t s = 0; s < vars.size(); ++s) {
        const int r = layout.reduced_index[vars[s]];
        if (r < 0) continue;
        entry_factor_.push_back(f);
        entry_slot_.push_back(static_cast<int>(s));
        entry_reduced_.push_back(r);
      }
    }
    const int e0 = entry_begin_[e], e1 = static_cast<int>(entry_factor_.size());
    pair_begin_[e] = static_cast<int>(pair_block_.size());
    for (int a = e0; a < e1; ++a) {
      for (int b = a; b < e1; ++b) pair_block_.push_back(block(entry_reduced_[a], entry_reduced_[b]));
    }
  }
  entry_begin_[ne] = static_cast<int>(entry_factor_.size());
  point_factor_begin_[ne] = static_cast<int>(point_factor_.size());
  pair_begin_[ne] = static_cast<int>(pair_block_.size());
  for (auto& row : row_blocks_) std::sort(row.begin(), row.end());

  int w_size = 0;
  for (size_t k = 0; k < entry_factor_.size(); ++k) {
    w_size += problem.dim(layout.reduced[entry_reduced_[k]]) * 3;
  }
  if (!fixed_ba_sizes_) {
    w_size = 0;
    for (int e = 0; e < ne; ++e) {
      for (int k = entry_begin_[e]; k < entry_begin_[e + 1]; ++k) {
        w_size += problem.dim(layout.reduced[entry_reduced_[k]]) * problem.dim(layout.eliminated[e]);
      }
    }
  }
  w_.assign(w_size, 0.0);
  int c_size = 0;
  for (int e = 0; e < ne; ++e) c_size += problem.dim(layout.eliminated[e]) * problem.dim(layout.eliminated[e]);
  c_inv_.assign(c_size, 0.0);
}

SchurComplementSolver::~SchurComplementSolver() = default;

template <int K, int RD, int ED>
Status SchurComplementSolver::Accumulate(const BlockJacobian& J, const Eigen::VectorXd& D) {
  const Problem& problem = *problem_;
  const ParameterLayout& layout = *layout_;
  const int m = J.num_factors();
  const int ne = static_cast<int>(layout.eliminated.size());
  const int nrp = layout.num_reduced_params;
  const int threads = options_.num_threads;
  const int chunks = std::max(NumChunks(m, threads), NumChunks(ne, threads));
  thread_values_.resize(chunks);
  thread_rhs_.resize(chunks);
  for (int t = 0; t < chunks; ++t) {
    thread_values_[t].assign(num_values_, 0.0);
    thread_rhs_[t].setZero(nrp);
  }
  const Eigen::VectorXd& r = J.residuals();

  // A: J_a^T J_b over the reduced slots of every factor; b_c = -J_c^T r.
  ParallelFor(m, threads, [&](int begin, int end, int t) {
    double* S = thread_values_[t].data();
    double* rhs = thread_rhs_[t].data();
    for (int f = begin; f < end; ++f) {
      const int k = J.residual_dim(f);
      const int ns = J.num_slots(f);
      const double* rf = r.data() + J.row_offset(f);
      int pair = factor_pair_begin_[f];
      for (int a = 0; a < ns; ++a) {
        const int va = J.slot_variable(f, a);
        const int ra = layout.reduced_index[va];
        if (ra < 0) continue;
        const int da = J.slot_dim(f, a);
        ConstRowMap<K, RD> Ja(J.slot_block(f, a), k, da);
        RowMap<RD, 1>(rhs + layout.offset[va], da) -= Ja.transpose() * ConstRowMap<K, 1>(rf, k);
        for (int b = a; b < ns; ++b) {
          const int vb = J.slot_variable(f, b);
          const int rb = layout.reduced_index[vb];
          if (rb < 0) continue;
          const int id = factor_pair_block_[pair++];
          const int db = J.slot_dim(f, b);
          ConstRowMap<K, RD> Jb(J.slot_block(f, b), k, db);
          const int rows = problem.dim(layout.reduced[block_row_[id]]);
          const int cols = problem.dim(layout.reduced[block_col_[id]]);
          RowMap<RD, RD> blk(S + block_value_[id], rows, cols);
          // lazyProduct: 9x2 * 2x9 would otherwise take Eigen's GEMM path (dims sum >= 20).
          AddOriented(Ja.transpose().lazyProduct(Jb), ra > rb, ra == rb && a != b, &blk);
        }
      }
    }
  });

  // Eliminate each point: C = sum J_e^T J_e + D_e, b_e = -J_e^T r, W = J_c^T J_e,
  // S -= W_a C^-1 W_b^T, b_c -= W C^-1 b_e.
  rhs_e_.setZero(layout.num_params - nrp);
  std::atomic<int> failed(ne);
  ParallelFor(ne, threads, [&](int begin, int end, int t) {
    double* S = thread_values_[t].data();
    double* rhs = thread_rhs_[t].data();
    int c_off = 0, w_off = 0;
    if (begin > 0) {
      // Offsets of point `begin` in c_inv_ and w_: uniform sizes make this O(1).
      if (ED != Eigen::Dynamic && RD != Eigen::Dynamic) {
        c_off = begin * ED * ED;
        w_off = entry_begin_[begin] * RD * ED;
      } else {
        for (int e = 0; e < begin; ++e) {
          const int de = problem.dim(layout.eliminated[e]);
          c_off += de * de;
          for (int k = entry_begin_[e]; k < entry_begin_[e + 1]; ++k) {
            w_off += problem.dim(layout.reduced[entry_reduced_[k]]) * de;
          }
        }
      }
    }
    for (int e = begin; e < end; ++e) {
      const int v = layout.eliminated[e];
      const int de = problem.dim(v);
      const int col_e = layout.offset[v];
      Eigen::Matrix<double, ED, ED> C = D.segment(col_e, de).asDiagonal();
      Eigen::Matrix<double, ED, 1> be = Eigen::Matrix<double, ED, 1>::Zero(de);
      for (int q = point_factor_begin_[e]; q < point_factor_begin_[e + 1]; ++q) {
        const int f = point_factor_[q];
        const int k = J.residual_dim(f);
        ConstRowMap<K, ED> Je(J.slot_block(f, point_factor_slot_[q]), k, de);
        C.noalias() += Je.transpose() * Je;
        be.noalias() -= Je.transpose() * ConstRowMap<K, 1>(r.data() + J.row_offset(f), k);
      }
      Eigen::LLT<Eigen::Matrix<double, ED, ED>> llt(C);
      // A pivot that rounding left barely positive is still a singular block
      // (a point seen once, D = 0): compare the pivots with the block's scale.
      const double scale = C.diagonal().cwiseAbs().maxCoeff();
      const double min_pivot = llt.info() == Eigen::Success
                                   ? llt.matrixLLT().diagonal().cwiseAbs2().minCoeff()
                                   : 0.0;
      if (llt.info() != Eigen::Success || !(min_pivot > kSingularPivot * scale) || !(scale > 0.0)) {
        int expected = failed.load();
        while (e < expected && !failed.compare_exchange_weak(expected, e)) {
        }
        return;
      }
      RowMap<ED, ED> Cinv(c_inv_.data() + c_off, de, de);
      Cinv = llt.solve(Eigen::Matrix<double, ED, ED>::Identity(de, de));
      c_off += de * de;
      rhs_e_.segment(col_e - nrp, de) = be;
      const Eigen::Matrix<double, ED, 1> Cinv_be = Cinv * be;

      const int e0 = entry_begin_[e], e1 = entry_begin_[e + 1];
      int w_k = w_off;
      for (int a = e0; a < e1; ++a) {
        const int f = entry_factor_[a];
        const int k = J.residual_dim(f);
        const int dc = problem.dim(layout.reduced[entry_reduced_[a]]);
        int e_slot = -1;
        for (int s = 0; s < J.num_slots(f); ++s) {
          if (J.slot_variable(f, s) == v) e_slot = s;
        }
        ConstRowMap<K, RD> Jc(J.slot_block(f, entry_slot_[a]), k, dc);
        ConstRowMap<K, ED> Je(J.slot_block(f, e_slot), k, de);
        RowMap<RD, ED> W(w_.data() + w_k, dc, de);
        W.noalias() = Jc.transpose().lazyProduct(Je);
        RowMap<RD, 1>(rhs + layout.offset[layout.reduced[entry_reduced_[a]]], dc).noalias() -= W * Cinv_be;
        w_k += dc * de;
      }
      int pair = pair_begin_[e];
      int wa_off = w_off;
      for (int a = e0; a < e1; ++a) {
        const int da = problem.dim(layout.reduced[entry_reduced_[a]]);
        RowMap<RD, ED> Wa(w_.data() + wa_off, da, de);
        const Eigen::Matrix<double, RD, ED> WaCinv = Wa * Cinv;
        int wb_off = wa_off;
        for (int b = a; b < e1; ++b) {
          const int db = problem.dim(layout.reduced[entry_reduced_[b]]);
          RowMap<RD, ED> Wb(w_.data() + wb_off, db, de);
          const int id = pair_block_[pair++];
          const int rows = problem.dim(layout.reduced[block_row_[id]]);
          const int cols = problem.dim(layout.reduced[block_col_[id]]);
          RowMap<RD, RD> blk(S + block_value_[id], rows, cols);
          const int ra = entry_reduced_[a], rb = entry_reduced_[b];
          AddOriented(-(WaCinv.lazyProduct(Wb.transpose())), ra > rb, ra == rb && a != b, &blk);
          wb_off += db * de;
        }
        wa_off += da * de;
      }
      w_off = w_k;
    }
  });
  if (failed.load() < ne) {
    const int v = layout.eliminated[failed.load()];
    std::ostringstream os;
    os << problem.VariableName(v) << " (observed by " << problem.factors_of(v).size()
       << " factors): its block of the normal equations is singular; the system is rank deficient";
    return Status::Numerical(os.str());
  }

  values_ = thread_values_[0];
  rhs_c_ = thread_rhs_[0];
  for (int t = 1; t < chunks; ++t) {
    for (int i = 0; i < num_values_; ++i) values_[i] += thread_values_[t][i];
    rhs_c_ += thread_rhs_[t];
  }
  const int nr = static_cast<int>(layout.reduced.size());
  for (int rr = 0; rr < nr; ++rr) {
    const int id = row_blocks_[rr].front().second;  // (rr, rr) sorts first in its row.
    const int d = problem.dim(layout.reduced[rr]);
    const int col = layout.offset[layout.reduced[rr]];
    for (int i = 0; i < d; ++i) values_[block_value_[id] + i * d + i] += D[col + i];
  }
  return Status::Ok();
}

template <int K, int RD, int ED>
void SchurComplementSolver::BackSubstitute(const BlockJacobian& J, const Eigen::VectorXd& x_c, Eigen::VectorXd* x) {
  const Problem& problem = *problem_;
  const ParameterLayout& layout = *layout_;
  const int ne = static_cast<int>(layout.eliminated.size());
  const int nrp = layout.num_reduced_params;
  x->resize(layout.num_params);
  x->head(nrp) = x_c;
  // Offsets per point, so chunks can start anywhere (sizes may differ).
  std::vector<int> c_off(ne + 1, 0), w_off(ne + 1, 0);
  for (int e = 0; e < ne; ++e) {
    const int de = problem.dim(layout.eliminated[e]);
    c_off[e + 1] = c_off[e] + de * de;
    int w = 0;
    for (int k = entry_begin_[e]; k < entry_begin_[e + 1]; ++k) w += problem.dim(layout.reduced[entry_reduced_[k]]) * de;
    w_off[e + 1] = w_off[e] + w;
  }
  (void)J;
  ParallelFor(ne, options_.num_threads, [&](int begin, int end, int) {
    for (int e = begin; e < end; ++e) {
      const int v = layout.eliminated[e];
      const int de = problem.dim(v);
      Eigen::Matrix<double, ED, 1> rhs = rhs_e_.segment(layout.offset[v] - nrp, de);
      int wk = w_off[e];
      for (int a = entry_begin_[e]; a < entry_begin_[e + 1]; ++a) {
        const int vc = layout.reduced[entry_reduced_[a]];
        const int dc = problem.dim(vc);
        ConstRowMap<RD, ED> W(w_.data() + wk, dc, de);
        rhs.noalias() -= W.transpose() * x_c.segment(layout.offset[vc], dc);
        wk += dc * de;
      }
      ConstRowMap<ED, ED> Cinv(c_inv_.data() + c_off[e], de, de);
      x->segment(layout.offset[v], de) = Cinv * rhs;
    }
  });
}

Status SchurComplementSolver::FactorAndSolveReduced(Eigen::VectorXd* x_c) {
  const Problem& problem = *problem_;
  const ParameterLayout& layout = *layout_;
  const int nrp = layout.num_reduced_params;
  const int nr = static_cast<int>(layout.reduced.size());
  if (nrp == 0) {
    x_c->resize(0);
    return Status::Ok();
  }
  if (nrp <= options_.dense_threshold) {
    Eigen::MatrixXd S = Eigen::MatrixXd::Zero(nrp, nrp);
    for (size_t id = 0; id < block_row_.size(); ++id) {
      const int vr = layout.reduced[block_row_[id]], vc = layout.reduced[block_col_[id]];
      const int dr = problem.dim(vr), dc = problem.dim(vc);
      S.block(layout.offset[vr], layout.offset[vc], dr, dc) =
          Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
              &values_[block_value_[id]], dr, dc);
    }
    // Upper triangle is complete; LLT reads the lower one.
    S.triangularView<Eigen::StrictlyLower>() = S.transpose();
    Eigen::LLT<Eigen::MatrixXd> llt(S);
    if (llt.info() != Eigen::Success) {
      return Status::Numerical("the reduced camera system is not positive definite (rank deficient)");
    }
    *x_c = llt.solve(rhs_c_);
    return Status::Ok();
  }
  if (cholmod_ == nullptr) {
    // Scalar CSC of the upper triangle: for each scalar column, the rows of
    // every block in that block column, in increasing row order.
    std::vector<std::vector<std::pair<int, int>>> col_blocks(nr);  // per block col: (row, id)
    for (size_t id = 0; id < block_row_.size(); ++id) col_blocks[block_col_[id]].emplace_back(block_row_[id], id);
    for (auto& c : col_blocks) std::sort(c.begin(), c.end());
    std::vector<int> col_ptr(nrp + 1, 0), row_idx;
    csc_source_.clear();
    for (int cb = 0; cb < nr; ++cb) {
      const int vc = layout.reduced[cb];
      const int dc = problem.dim(vc);
      for (int j = 0; j < dc; ++j) {
        const int col = layout.offset[vc] + j;
        for (const auto& [rb, id] : col_blocks[cb]) {
          const int vr = layout.reduced[rb];
          const int dr = problem.dim(vr);
          for (int i = 0; i < dr; ++i) {
            const int row = layout.offset[vr] + i;
            if (row > col) break;
            row_idx.push_back(row);
            csc_source_.push_back(block_value_[id] + i * dc + j);
          }
        }
        col_ptr[col + 1] = static_cast<int>(row_idx.size());
      }
    }
    cholmod_ = std::make_unique<CholmodCholesky>(nrp, std::move(col_ptr), std::move(row_idx));
  }
  csc_values_.resize(csc_source_.size());
  for (size_t i = 0; i < csc_source_.size(); ++i) csc_values_[i] = values_[csc_source_[i]];
  int failed_column = -1;
  Status status = cholmod_->Factorize(csc_values_, &failed_column);
  if (!status.ok()) {
    for (int rr = 0; rr < nr && failed_column >= 0; ++rr) {
      const int v = layout.reduced[rr];
      if (failed_column >= layout.offset[v] && failed_column < layout.offset[v] + problem.dim(v)) {
        return Status::Numerical(status.message() + ", in " + problem.VariableName(v) + "; the system is rank deficient");
      }
    }
    return status;
  }
  cholmod_->Solve(rhs_c_, x_c);
  return Status::Ok();
}

Status SchurComplementSolver::Solve(const BlockJacobian& jacobian, const Eigen::VectorXd& D, Eigen::VectorXd* x) {
  RISE_CHECK(D.size() == layout_->num_params) << D.size() << " vs " << layout_->num_params;
  Status status = fixed_ba_sizes_ ? Accumulate<2, 9, 3>(jacobian, D)
                                  : Accumulate<Eigen::Dynamic, Eigen::Dynamic, Eigen::Dynamic>(jacobian, D);
  if (!status.ok()) return status;
  Eigen::VectorXd x_c;
  status = FactorAndSolveReduced(&x_c);
  if (!status.ok()) return status;
  if (fixed_ba_sizes_) {
    BackSubstitute<2, 9, 3>(jacobian, x_c, x);
  } else {
    BackSubstitute<Eigen::Dynamic, Eigen::Dynamic, Eigen::Dynamic>(jacobian, x_c, x);
  }
  if (!x->allFinite()) return Status::Numerical("the linear solve produced a non-finite step");
  return Status::Ok();
}

}  // namespace rise::internal
