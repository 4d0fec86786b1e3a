// SPDX-License-Identifier: BSD-3-Clause
#include "rise/linear/marginals.h"

#include <random>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Dense>
#include <Eigen/SparseCholesky>
#include <gtest/gtest.h>

namespace rise {
namespace {

// A sparse SPD matrix with a random block pattern (blocks of 1-4 columns),
// well conditioned enough that the dense inverse is a fair reference.
Eigen::SparseMatrix<double> RandomSpd(int num_blocks, double density, unsigned seed, std::vector<int>* block_start) {
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> dim(1, 4);
  std::uniform_real_distribution<double> u(-1.0, 1.0), coin(0.0, 1.0);
  block_start->assign(1, 0);
  for (int b = 0; b < num_blocks; ++b) block_start->push_back(block_start->back() + dim(rng));
  const int n = block_start->back();
  // A = J^T J + I for a J whose rows each touch two blocks: the pattern of a
  // factor graph.
  std::vector<Eigen::Triplet<double>> rows;
  int r = 0;
  for (int a = 0; a < num_blocks; ++a) {
    for (int b = a; b < num_blocks; ++b) {
      if (b != a && b != a + 1 && coin(rng) > density) continue;
      for (int k = 0; k < 3; ++k, ++r) {
        for (int c = (*block_start)[a]; c < (*block_start)[a + 1]; ++c) rows.emplace_back(r, c, u(rng));
        if (b == a) continue;
        for (int c = (*block_start)[b]; c < (*block_start)[b + 1]; ++c) rows.emplace_back(r, c, u(rng));
      }
    }
  }
  Eigen::SparseMatrix<double> J(r, n);
  J.setFromTriplets(rows.begin(), rows.end());
  Eigen::SparseMatrix<double> I(n, n);
  I.setIdentity();
  Eigen::SparseMatrix<double> A = Eigen::SparseMatrix<double>(J.transpose() * J) + 0.1 * I;
  A.makeCompressed();
  return A;
}

TEST(MarginalsTest, InverseOnTheFactorPatternMatchesTheDenseInverse) {
  std::vector<int> blocks;
  const Eigen::SparseMatrix<double> A = RandomSpd(30, 0.08, 3, &blocks);
  Eigen::SimplicialLLT<Eigen::SparseMatrix<double>, Eigen::Lower, Eigen::NaturalOrdering<int>> llt(A);
  ASSERT_EQ(llt.info(), Eigen::Success);
  Eigen::SparseMatrix<double> L = llt.matrixL();
  L.makeCompressed();
  Result<Eigen::SparseMatrix<double>> result = InverseOnFactorPattern(L);
  ASSERT_TRUE(result.ok()) << result.status().message();
  const Eigen::SparseMatrix<double>& Z = *result;
  const Eigen::MatrixXd inverse = Eigen::MatrixXd(A).inverse();
  int checked = 0;
  for (int c = 0; c < Z.outerSize(); ++c) {
    for (Eigen::SparseMatrix<double>::InnerIterator it(Z, c); it; ++it) {
      EXPECT_NEAR(it.value(), inverse(it.row(), it.col()), 1e-10 * inverse.cwiseAbs().maxCoeff())
          << it.row() << ", " << it.col();
      ++checked;
    }
  }
  // Fill makes the pattern more than the diagonal and A's own entries.
  EXPECT_GT(checked, A.nonZeros() / 2);
  // The same blocks through the factor-order entry point.
  Result<std::vector<Eigen::MatrixXd>> b = MarginalBlocksOfFactor(L, {{blocks[3], blocks[4] - blocks[3]}, {0, 1}});
  ASSERT_TRUE(b.ok()) << b.status().message();
  const int s3 = blocks[3], d3 = blocks[4] - blocks[3];
  EXPECT_LE(((*b)[0] - inverse.block(s3, s3, d3, d3)).norm(), 1e-10 * inverse.block(s3, s3, d3, d3).norm());
  EXPECT_NEAR((*b)[1](0, 0), inverse(0, 0), 1e-10 * inverse(0, 0));
  EXPECT_FALSE(MarginalBlocksOfFactor(L, {{static_cast<int>(L.cols()) - 1, 2}}).ok());
}

TEST(MarginalsTest, AFactorWithoutItsFillIsRefusedNotMisread) {
  // Column 0 reaches rows 1 and 2, so eliminating it fills (2, 1); an L
  // without that entry is no Cholesky factor, and Z_21 would be missing.
  Eigen::SparseMatrix<double> L(3, 3);
  std::vector<Eigen::Triplet<double>> t = {{0, 0, 2.0}, {1, 0, 0.5}, {2, 0, 0.5}, {1, 1, 1.5}, {2, 2, 1.0}};
  L.setFromTriplets(t.begin(), t.end());
  L.makeCompressed();
  Result<Eigen::SparseMatrix<double>> z = InverseOnFactorPattern(L);
  ASSERT_FALSE(z.ok());
  EXPECT_EQ(z.status().code(), Status::Code::kInvalidArgument);
  EXPECT_NE(z.status().message().find("not closed"), std::string::npos) << z.status().message();
  std::vector<Eigen::Triplet<double>> filled = t;
  filled.emplace_back(2, 1, 0.0);  // a structural zero is fine.
  L.setFromTriplets(filled.begin(), filled.end());
  L.makeCompressed();
  ASSERT_TRUE(InverseOnFactorPattern(L).ok());
  const Eigen::MatrixXd dense = Eigen::MatrixXd(L);
  const Eigen::MatrixXd inverse = (dense * dense.transpose()).inverse();
  EXPECT_NEAR(InverseOnFactorPattern(L)->coeff(2, 1), inverse(2, 1), 1e-14);
}

TEST(MarginalsTest, DiagonalBlocksMatchTheDenseInverseUnderAnyOrdering) {
  std::vector<int> blocks;
  const Eigen::SparseMatrix<double> A = RandomSpd(60, 0.05, 11, &blocks);
  const Eigen::MatrixXd inverse = Eigen::MatrixXd(A).inverse();
  std::vector<int> wanted = {59, 0, 17, 33, 17};
  // Only the upper triangle is read: hand over the full matrix to check that.
  Result<MarginalBlocks> m = ComputeMarginalBlocks(A, blocks, wanted);
  ASSERT_TRUE(m.ok()) << m.status().message();
  ASSERT_EQ(m->blocks.size(), wanted.size());
  EXPECT_GT(m->factor_nonzeros, 0);
  for (size_t w = 0; w < wanted.size(); ++w) {
    const int s = blocks[wanted[w]];
    const int d = blocks[wanted[w] + 1] - s;
    const Eigen::MatrixXd expected = inverse.block(s, s, d, d);
    EXPECT_LE((m->blocks[w] - expected).norm(), 1e-10 * expected.norm()) << "block " << wanted[w];
  }
}

TEST(MarginalsTest, RankDeficiencyNamesTheColumnWhereItShows) {
  // Two blocks that only ever appear as their difference: a free gauge.
  Eigen::SparseMatrix<double> A(4, 4);
  std::vector<Eigen::Triplet<double>> t = {{0, 0, 1.0}, {1, 1, 1.0}, {0, 1, -1.0}, {1, 0, -1.0}, {2, 2, 2.0},
                                           {3, 3, 1.0}, {2, 3, 0.5}, {3, 2, 0.5}};
  A.setFromTriplets(t.begin(), t.end());
  int failed = -2;
  Result<MarginalBlocks> m = ComputeMarginalBlocks(A, {0, 1, 2, 4}, {2}, MarginalBlocksOptions(), &failed);
  ASSERT_FALSE(m.ok());
  EXPECT_EQ(m.status().code(), Status::Code::kNumerical);
  EXPECT_TRUE(failed == 0 || failed == 1) << failed;
  EXPECT_NE(m.status().message().find("column"), std::string::npos) << m.status().message();
}

TEST(MarginalsTest, AnIndefiniteMatrixIsAnErrorNotAnAbort) {
  Eigen::SparseMatrix<double> A(2, 2);
  std::vector<Eigen::Triplet<double>> t = {{0, 0, 1.0}, {1, 1, -1.0}};
  A.setFromTriplets(t.begin(), t.end());
  int failed = -2;
  Result<MarginalBlocks> m = ComputeMarginalBlocks(A, {0, 1, 2}, {0, 1}, MarginalBlocksOptions(), &failed);
  ASSERT_FALSE(m.ok());
  EXPECT_EQ(failed, 1);
}

}  // namespace
}  // namespace rise
