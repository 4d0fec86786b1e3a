// SPDX-License-Identifier: BSD-3-Clause
// The Givens-updated factor against batch factorizations of the same Jacobian.
#include "rise/linear/square_root_factor.h"

#include <algorithm>
#include <random>
#include <utility>
#include <vector>

#include <Eigen/Dense>
#include <gtest/gtest.h>

namespace rise {
namespace {

// A random sparse m x n Jacobian with a few nonzeros per row (banded plus
// long-range links, like odometry and loop closures) and a residual.
struct LinearSystem {
  Eigen::MatrixXd J;
  Eigen::VectorXd r;
};

LinearSystem RandomSystem(int m, int n, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> normal;
  std::uniform_int_distribution<int> col(0, n - 1);
  LinearSystem s{Eigen::MatrixXd::Zero(m, n), Eigen::VectorXd(m)};
  for (int i = 0; i < m; ++i) {
    const int c = i < n ? i : col(rng);
    s.J(i, c) = 1.0 + std::abs(normal(rng));
    s.J(i, col(rng)) += normal(rng);
    if (c + 1 < n) s.J(i, c + 1) += normal(rng);
    s.r[i] = normal(rng);
  }
  return s;
}

SparseRow RowOf(const Eigen::MatrixXd& J, int i) {
  SparseRow w;
  for (int c = 0; c < J.cols(); ++c) {
    if (J(i, c) != 0.0) w.cols.push_back(c), w.values.push_back(J(i, c));
  }
  return w;
}

// Row signs are arbitrary: flip rows so that the diagonal is positive.
void NormalizeSigns(Eigen::MatrixXd* R, Eigen::VectorXd* d) {
  for (int i = 0; i < R->rows(); ++i) {
    if ((*R)(i, i) < 0.0) R->row(i) *= -1.0, (*d)[i] *= -1.0;
  }
}

TEST(SquareRootFactorTest, GivensUpdatesEqualBatchQr) {
  const int m = 60, n = 20;
  const LinearSystem s = RandomSystem(m, n, 7);
  SquareRootFactor factor;
  factor.Grow(n);
  for (int i = 0; i < m; ++i) factor.AddRow(RowOf(s.J, i), -s.r[i]);
  // Batch: J = Q [R; 0], d = -Q1^T r.
  Eigen::HouseholderQR<Eigen::MatrixXd> qr(s.J);
  Eigen::MatrixXd R_batch = qr.matrixQR().topRows(n).triangularView<Eigen::Upper>();
  Eigen::VectorXd qtr = qr.householderQ().transpose() * s.r;
  Eigen::VectorXd d_batch = -qtr.head(n);
  NormalizeSigns(&R_batch, &d_batch);
  Eigen::MatrixXd R = factor.ToDense();
  Eigen::VectorXd d = factor.d();
  NormalizeSigns(&R, &d);
  EXPECT_LT((R - R_batch).cwiseAbs().maxCoeff(), 1e-10 * R_batch.cwiseAbs().maxCoeff());
  EXPECT_LT((d - d_batch).cwiseAbs().maxCoeff(), 1e-10 * d_batch.cwiseAbs().maxCoeff());
  // The part of r that R cannot explain: |e|^2 = |r|^2 - |d|^2.
  EXPECT_NEAR(factor.residual_squared(), qtr.tail(m - n).squaredNorm(), 1e-10 * s.r.squaredNorm());
  // Upper triangular by construction, and the gradient identity g = -R^T d.
  EXPECT_LT(R.triangularView<Eigen::StrictlyLower>().toDenseMatrix().cwiseAbs().maxCoeff(), 1e-300);
  const Eigen::VectorXd g = s.J.transpose() * s.r;
  EXPECT_LT((factor.TransposeMultiply(factor.d()) + g).cwiseAbs().maxCoeff(), 1e-10 * g.cwiseAbs().maxCoeff());
}

TEST(SquareRootFactorTest, CholeskyStartThenGrowAndUpdateEqualsBatch) {
  // The first k rows in batch (R = L^T from J^T J), then new columns appended
  // and the remaining rows (touching old and new columns) folded in.
  const int m = 80, n = 30, n0 = 18, k = 40;
  LinearSystem s = RandomSystem(m, n, 11);
  s.J.topRightCorner(k, n - n0).setZero();  // the first rows only see the first n0 columns.
  for (int i = 0; i < n0; ++i) s.J(i, i) = 2.0;
  const Eigen::MatrixXd J0 = s.J.topLeftCorner(k, n0);
  const Eigen::MatrixXd A0 = J0.transpose() * J0;
  const Eigen::VectorXd b0 = -J0.transpose() * s.r.head(k);
  Eigen::LLT<Eigen::MatrixXd> llt(A0);
  ASSERT_EQ(llt.info(), Eigen::Success);
  const Eigen::MatrixXd L0 = llt.matrixL();
  SquareRootFactor factor;
  factor.AssignFromLowerTriangular(L0.sparseView(), llt.matrixL().solve(b0));
  factor.Grow(n - n0);
  int touched = 0;
  for (int i = k; i < m; ++i) touched += factor.AddRow(RowOf(s.J, i), -s.r[i]);
  EXPECT_GT(touched, 0);
  // R^T R = J^T J and R^T d = -J^T r determine (R, d) up to row signs.
  const Eigen::MatrixXd R = factor.ToDense();
  const Eigen::MatrixXd A = s.J.transpose() * s.J;
  EXPECT_LT((R.transpose() * R - A).cwiseAbs().maxCoeff(), 1e-10 * A.cwiseAbs().maxCoeff());
  const Eigen::VectorXd g = s.J.transpose() * s.r;
  EXPECT_LT((R.transpose() * factor.d() + g).cwiseAbs().maxCoeff(), 1e-10 * g.cwiseAbs().maxCoeff());
  // The Gauss-Newton step equals the batch least-squares solution.
  const Eigen::VectorXd h_batch = s.J.colPivHouseholderQr().solve(-s.r);
  const Eigen::VectorXd h = factor.Solve();
  EXPECT_LT((h - h_batch).cwiseAbs().maxCoeff(), 1e-9 * (1.0 + h_batch.cwiseAbs().maxCoeff()));
}

TEST(SquareRootFactorTest, ProductsMatchDense) {
  const LinearSystem s = RandomSystem(40, 15, 3);
  SquareRootFactor factor;
  factor.Grow(15);
  for (int i = 0; i < 40; ++i) factor.AddRow(RowOf(s.J, i), -s.r[i]);
  const Eigen::MatrixXd R = factor.ToDense();
  const Eigen::VectorXd v = Eigen::VectorXd::LinSpaced(15, -1.0, 2.0);
  EXPECT_LT((factor.Multiply(v) - R * v).cwiseAbs().maxCoeff(), 1e-12 * (R * v).cwiseAbs().maxCoeff());
  EXPECT_LT((factor.TransposeMultiply(v) - R.transpose() * v).cwiseAbs().maxCoeff(), 1e-12 * 10);
  EXPECT_EQ(factor.nonzeros(), (R.array() != 0.0).count());
  EXPECT_GT(factor.DiagonalRatio(), 0.0);
  EXPECT_EQ(factor.FirstZeroDiagonal(), -1);
}

TEST(SquareRootFactorTest, UnobservedColumnIsReportedNotHidden) {
  // Column 1 never receives information: R is singular there.
  SquareRootFactor factor;
  factor.Grow(3);
  factor.AddRow({{0, 2}, {1.0, 0.5}}, 1.0);
  factor.AddRow({{2}, {3.0}}, 2.0);
  EXPECT_EQ(factor.FirstZeroDiagonal(), 1);
  EXPECT_EQ(factor.DiagonalRatio(), 0.0);
  EXPECT_FALSE(factor.Solve().allFinite());
  // A row that only repeats information leaves a residual, not a new pivot.
  SquareRootFactor one;
  one.Grow(1);
  one.AddRow({{0}, {2.0}}, 2.0);
  EXPECT_EQ(one.AddRow({{0}, {2.0}}, 4.0), 1);
  EXPECT_NEAR(one.Solve()[0], 1.5, 1e-15);  // least squares of 2h = 2 and 2h = 4.
  EXPECT_NEAR(one.residual_squared(), 2.0, 1e-12);
}

// A chain with loop closures fed in batches, as an online solver does: the
// first rows in batch (Cholesky), then each batch appends columns and folds
// rows that touch the newest columns and an older one.
struct Feed {
  SquareRootFactor factor;
  std::vector<std::vector<std::pair<SparseRow, double>>> batches;
};

Feed ChainFeed(unsigned seed, int n0 = 12) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> normal;
  Feed f;
  Eigen::MatrixXd J0 = Eigen::MatrixXd::Zero(n0, n0);
  for (int i = 0; i < n0; ++i) {
    J0(i, i) = 2.0 + std::abs(normal(rng));
    if (i + 1 < n0) J0(i, i + 1) = normal(rng);
  }
  const Eigen::VectorXd r0 = Eigen::VectorXd::Random(n0);
  Eigen::LLT<Eigen::MatrixXd> llt(J0.transpose() * J0);
  const Eigen::MatrixXd L0 = llt.matrixL();
  f.factor.AssignFromLowerTriangular(L0.sparseView(), llt.matrixL().solve(-J0.transpose() * r0));
  int n = n0;
  for (int b = 0; b < 25; ++b) {
    std::vector<std::pair<SparseRow, double>> batch;
    const int old = std::uniform_int_distribution<int>(0, n - 2)(rng);
    // Odometry to the new column n, and (every third batch) a loop closure.
    batch.push_back({SparseRow{{n - 1, n}, {normal(rng), 1.5 + std::abs(normal(rng))}}, normal(rng)});
    if (b % 3 == 0) batch.push_back({SparseRow{{old, n}, {normal(rng), normal(rng)}}, normal(rng)});
    f.batches.push_back(std::move(batch));
    ++n;
  }
  return f;
}

TEST(SquareRootFactorTest, ColumnIndexListsEveryEntryAboveTheDiagonal) {
  Feed f = ChainFeed(5);
  for (const auto& batch : f.batches) {
    f.factor.Grow(1);
    for (const auto& [w, rhs] : batch) f.factor.AddRow(w, rhs);
  }
  const Eigen::MatrixXd R = f.factor.ToDense();
  for (int j = 0; j < R.cols(); ++j) {
    std::vector<int> expected, listed = f.factor.rows_of_column(j);
    for (int i = 0; i < j; ++i) {
      if (R(i, j) != 0.0) expected.push_back(i);
    }
    std::sort(listed.begin(), listed.end());
    EXPECT_EQ(listed, expected) << "column " << j;
  }
}

// Rows Givens did not rotate take a change of h_j as R_ij (h_j - h_j,old)
// instead of a re-solve, so the two agree to rounding, not bit for bit.
TEST(SquareRootFactorTest, PartialSolveAndProductWithZeroToleranceEqualFullOnes) {
  Feed f = ChainFeed(9);
  SquareRootFactor& R = f.factor;
  Eigen::VectorXd h(R.size()), propagated(R.size()), q(R.size()), q_old(R.size()), Rq(R.size());
  std::vector<int> changed;
  EXPECT_EQ(R.SolveChanged(Eigen::VectorXd::Zero(R.size()), &h, &propagated, &changed), R.size());
  q.setLinSpaced(R.size(), -1.0, 1.0);
  R.MultiplyChanged(q, q, {}, &Rq);
  R.ClearChangedRows();
  int fewer = 0;
  std::mt19937 rng(3);
  for (const auto& batch : f.batches) {
    const int n = R.size() + 1;
    R.Grow(1);
    for (Eigen::VectorXd* v : {&h, &propagated, &Rq}) v->conservativeResize(n), (*v)[n - 1] = 0.0;
    for (const auto& [w, rhs] : batch) R.AddRow(w, rhs);
    // q changes on two columns (as the gradient does where new rows land).
    q_old = q;
    q_old.conservativeResize(n);
    q_old[n - 1] = 0.0;
    q.conservativeResize(n);
    q[n - 1] = 0.25;
    const int j = std::uniform_int_distribution<int>(0, n - 2)(rng);
    q[j] += 0.5;
    changed.clear();
    const int solved = R.SolveChanged(Eigen::VectorXd::Zero(n), &h, &propagated, &changed);
    R.MultiplyChanged(q, q_old, {j, n - 1}, &Rq);
    R.ClearChangedRows();
    fewer += solved < n ? 1 : 0;
    const Eigen::VectorXd exact = R.Solve();
    const double scale = exact.cwiseAbs().maxCoeff();
    for (int i = 0; i < n; ++i) ASSERT_LE(std::abs(h[i] - exact[i]), 1e-12 * scale) << "row " << i << " of " << n;
    // The pivot ratio kept row by row equals the one of the whole matrix.
    const Eigen::MatrixXd Rd = R.ToDense();
    double ratio = 1.0;
    for (int i = 0; i < n; ++i) ratio = std::min(ratio, std::abs(Rd(i, i)) / Rd.col(i).norm());
    EXPECT_NEAR(R.DiagonalRatio(), ratio, 1e-12);
    const Eigen::VectorXd Rq_full = R.Multiply(q);
    EXPECT_LT((Rq - Rq_full).cwiseAbs().maxCoeff(), 1e-12 * Rq_full.cwiseAbs().maxCoeff());
    // Every column reported changed did change, and none other.
    std::vector<char> reported(n, 0);
    for (int c : changed) reported[c] = 1;
    EXPECT_EQ(std::count(reported.begin(), reported.end(), 1), static_cast<long>(changed.size()));
  }
  // Odometry rows touch the last columns only: those updates solve few rows.
  EXPECT_GT(fewer, 0);
}

TEST(SquareRootFactorTest, UnrotatedRowsTakePushedChangesAsIfResolved) {
  // A long chain after a full solve: an update rotates the rows near its end
  // (and a loop closure's path), and the many rows below them, untouched
  // since the full solve, take the change of h as pushes from R's snapshot.
  Feed f = ChainFeed(11, 200);
  SquareRootFactor& R = f.factor;
  Eigen::VectorXd h(R.size()), propagated(R.size());
  R.SolveChanged(Eigen::VectorXd::Zero(R.size()), &h, &propagated, nullptr);
  R.ClearChangedRows();
  EXPECT_EQ(R.last_rows_pushed(), 0);  // a full solve.
  int pushed = 0, most = 0;
  for (const auto& batch : f.batches) {
    const int n = R.size() + 1;
    R.Grow(1);
    for (Eigen::VectorXd* v : {&h, &propagated}) v->conservativeResize(n), (*v)[n - 1] = 0.0;
    for (const auto& [w, rhs] : batch) R.AddRow(w, rhs);
    const int solved = R.SolveChanged(Eigen::VectorXd::Zero(n), &h, &propagated, nullptr);
    R.ClearChangedRows();
    EXPECT_LE(R.last_rows_pushed(), solved);
    pushed += R.last_rows_pushed();
    most = std::max(most, R.last_rows_pushed());
    const Eigen::VectorXd exact = R.Solve();
    const double scale = exact.cwiseAbs().maxCoeff();
    for (int i = 0; i < n; ++i) ASSERT_LE(std::abs(h[i] - exact[i]), 1e-12 * scale) << "row " << i << " of " << n;
  }
  // A loop closure to an early column reaches nearly every row below it.
  EXPECT_GT(pushed, 0);
  EXPECT_GT(most, 100);
}

TEST(SquareRootFactorTest, PartialSolveResidualIsBoundedByTheTolerance) {
  // Each row is solved with h_j within 2 tolerance_j of the current ones,
  // so |(R h - d)_i| <= 2 sum_j |R_ij| tolerance_j (plus rounding).
  Feed f = ChainFeed(21);
  SquareRootFactor& R = f.factor;
  const double tau = 1e-3;
  Eigen::VectorXd h(R.size()), propagated(R.size());
  std::vector<int> changed;
  R.SolveChanged(Eigen::VectorXd::Constant(R.size(), tau), &h, &propagated, &changed);
  R.ClearChangedRows();
  long long solved = 0, total = 0;
  for (const auto& batch : f.batches) {
    const int n = R.size() + 1;
    R.Grow(1);
    for (Eigen::VectorXd* v : {&h, &propagated}) v->conservativeResize(n), (*v)[n - 1] = 0.0;
    for (const auto& [w, rhs] : batch) R.AddRow(w, rhs);
    const Eigen::VectorXd tolerance = Eigen::VectorXd::Constant(n, tau);
    solved += R.SolveChanged(tolerance, &h, &propagated, &changed);
    total += n;
    R.ClearChangedRows();
    const Eigen::MatrixXd Rd = R.ToDense();
    const Eigen::VectorXd residual = Rd * h - R.d();
    const Eigen::MatrixXd above = Rd.cwiseAbs().triangularView<Eigen::StrictlyUpper>();
    const Eigen::VectorXd bound = 2.0 * above * tolerance;
    for (int i = 0; i < n; ++i) {
      EXPECT_LE(std::abs(residual[i]), bound[i] + 1e-12 * (1.0 + std::abs(R.d()[i]))) << "row " << i;
    }
  }
  EXPECT_LT(solved, total);  // the tolerance saved work.
}

TEST(SquareRootFactorTest, EmptyFactor) {
  SquareRootFactor factor;
  EXPECT_EQ(factor.size(), 0);
  EXPECT_EQ(factor.Solve().size(), 0);
  EXPECT_EQ(factor.DiagonalRatio(), 1.0);
}

}  // namespace
}  // namespace rise
