// SPDX-License-Identifier: BSD-3-Clause
// The dense root's parallel Cholesky against Eigen's LLT: the same factor to
// rounding for every panel boundary and thread count, failure on a matrix
// that is not positive definite, and the upper triangle left alone.
#include "linear/schur_kernels.h"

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

}  // namespace
}  // namespace rise::internal
