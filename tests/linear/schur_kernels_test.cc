// SPDX-License-Identifier: BSD-3-Clause
// The dense root's parallel Cholesky against Eigen's LLT: the same factor to
// rounding for every panel boundary and thread count, failure on a matrix
// that is not positive definite, and the upper triangle left alone; the
// root's block updates against their definition.
#include "linear/schur_kernels.h"

#include <random>
#include <vector>

#include <Eigen/Cholesky>
#include <gtest/gtest.h>

namespace rise::internal {
namespace {

Eigen::MatrixXd RandomSpd(int n, unsigned seed) {
  std::srand(seed);
  const Eigen::MatrixXd J = Eigen::MatrixXd::Random(n + 7, n);
  return J.transpose() * J + 1e-3 * Eigen::MatrixXd::Identity(n, n);
}

TEST(ParallelLowerCholeskyTest, EqualsEigensLltForEveryPanelBoundaryAndThreadCount) {
  for (int n : {1, 5, 95, 96, 97, 192, 300, 657}) {
    const Eigen::MatrixXd S = RandomSpd(n, 7u + n);
    const Eigen::MatrixXd expected = Eigen::LLT<Eigen::MatrixXd>(S).matrixL();
    for (int threads : {1, 2, 3}) {
      Eigen::MatrixXd A = S;
      A.triangularView<Eigen::StrictlyUpper>().setConstant(42.0);
      ASSERT_TRUE(ParallelLowerCholesky(A, threads)) << n << " " << threads;
      const Eigen::MatrixXd L = A.triangularView<Eigen::Lower>();
      EXPECT_LE((L - expected).cwiseAbs().maxCoeff(), 1e-12 * expected.cwiseAbs().maxCoeff()) << n << " " << threads;
      for (int j = 1; j < n; ++j) {
        for (int i = 0; i < j; ++i) ASSERT_EQ(A(i, j), 42.0) << "upper (" << i << ", " << j << ")";
      }
    }
  }
}

TEST(ParallelLowerCholeskyTest, FailsOnAMatrixThatIsNotPositiveDefinite) {
  for (int bad : {3, 150, 299}) {
    Eigen::MatrixXd A = RandomSpd(300, 11u);
    A(bad, bad) = -1.0;
    EXPECT_FALSE(ParallelLowerCholesky(A, 2)) << bad;
  }
}

// Every shape AddOuterBlock dispatches (the vectorized 9 x 9 and 6 x 6
// blocks, the general loop) adds c A^T B into its
// block of S and writes nothing else, whatever the strides.
TEST(AddOuterBlockTest, EveryShapeAddsItsProductIntoItsBlockAlone) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int da : {3, 6, 9}) {
    for (int db : {3, 6, 9}) {
      for (int rows : {1, 2, 3, 4, 5, 6, 7}) {
        const int ld = 40, rc_a = 13, rc_b = 7, stride_a = 11, stride_b = 12;
        Eigen::MatrixXd S = Eigen::MatrixXd::NullaryExpr(ld, ld, [&] { return u(rng); });
        std::vector<double> A(rows * stride_a), B(rows * stride_b);
        for (double& x : A) x = u(rng);
        for (double& x : B) x = u(rng);
        Eigen::MatrixXd expected = S;
        for (int x = 0; x < da; ++x) {
          for (int y = 0; y < db; ++y) {
            double s = 0.0;
            for (int i = 0; i < rows; ++i) s += A[i * stride_a + x] * B[i * stride_b + y];
            expected(rc_a + x, rc_b + y) += -0.5 * s;
          }
        }
        AddOuterBlock(S.data(), ld, rc_a, rc_b, A.data(), stride_a, B.data(), stride_b, rows, da, db, -0.5);
        EXPECT_LT((S - expected).cwiseAbs().maxCoeff(), 1e-14) << rows << " x " << da << " x " << db;
      }
    }
  }
}

}  // namespace
}  // namespace rise::internal
