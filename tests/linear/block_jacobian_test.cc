// SPDX-License-Identifier: BSD-3-Clause
// MakeParameterLayout (reduced variables first, then eliminated points,
// constants skipped, coupled points kept reduced) and BlockJacobian's
// products (Multiply, TransposeMultiply, ColumnSquaredNorms) against the
// dense J assembled from its blocks, with 1 and 2 threads, on small
// synthetic BA problems (MakeSyntheticBal) with and without constant
// variables and robust kernels.
#include "rise/linear/block_jacobian.h"

#include <algorithm>
#include <cstdint>
#include <limits>
#include <memory>
#include <ostream>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <gtest/gtest.h>

#include "rise/io/bal.h"
#include "rise/io/synthetic_bal.h"
#include "rise/model/problem.h"

namespace rise {
namespace {

struct Scene {
  Problem problem;
  BalProblemIds ids;
};

Scene MakeScene(int num_cameras, int num_points, std::uint64_t seed, const RobustKernel& kernel) {
  SyntheticBalOptions options;
  options.num_cameras = num_cameras;
  options.num_points = num_points;
  options.seed = seed;
  const SyntheticBal bal = MakeSyntheticBal(options);
  Scene scene;
  scene.ids = AddBalToProblem(bal.problem, kernel, &scene.problem);
  return scene;
}

// J assembled densely from its row blocks: block (f, s) sits at rows
// row_offset(f) .. + residual_dim(f), columns slot_col(f, s) .. + slot_dim(f, s).
Eigen::MatrixXd DenseJacobian(const BlockJacobian& J) {
  Eigen::MatrixXd dense = Eigen::MatrixXd::Zero(J.num_rows(), J.num_cols());
  for (int f = 0; f < J.num_factors(); ++f) {
    for (int s = 0; s < J.num_slots(f); ++s) {
      const double* block = J.slot_block(f, s);
      if (block == nullptr) {
        EXPECT_EQ(J.slot_col(f, s), -1);
        continue;
      }
      const int k = J.residual_dim(f), d = J.slot_dim(f, s);
      dense.block(J.row_offset(f), J.slot_col(f, s), k, d) +=
          Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(block, k, d);
    }
  }
  return dense;
}

Eigen::VectorXd RandomVector(int n, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  Eigen::VectorXd v(n);
  for (int i = 0; i < n; ++i) v[i] = normal(rng);
  return v;
}

// Relative error with an absolute floor (entries of exact zeros compare to 0).
double RelativeError(const Eigen::VectorXd& got, const Eigen::VectorXd& want) {
  return (got - want).norm() / std::max(want.norm(), 1e-300);
}

TEST(ParameterLayoutTest, CamerasFirstThenPointsSkippingConstants) {
  Scene scene = MakeScene(4, 20, 3, RobustKernel());
  Problem& problem = scene.problem;
  problem.SetConstant(scene.ids.cameras[1], true);
  problem.SetConstant(scene.ids.points[5], true);
  const ParameterLayout layout = MakeParameterLayout(problem, /*eliminate_points=*/true);

  const std::vector<int> reduced = {scene.ids.cameras[0], scene.ids.cameras[2], scene.ids.cameras[3]};
  EXPECT_EQ(layout.reduced, reduced);
  std::vector<int> eliminated;
  for (int i = 0; i < 20; ++i) {
    if (i != 5) eliminated.push_back(scene.ids.points[i]);
  }
  EXPECT_EQ(layout.eliminated, eliminated);
  EXPECT_EQ(layout.num_reduced_params, 27);
  EXPECT_EQ(layout.num_params, 27 + 19 * 3);

  // Offsets are contiguous in step-vector order: reduced first, then eliminated.
  int expected = 0;
  for (size_t i = 0; i < layout.reduced.size(); ++i) {
    const int v = layout.reduced[i];
    EXPECT_EQ(layout.offset[v], expected);
    EXPECT_EQ(layout.reduced_index[v], static_cast<int>(i));
    EXPECT_EQ(layout.eliminated_index[v], -1);
    expected += problem.dim(v);
  }
  for (size_t i = 0; i < layout.eliminated.size(); ++i) {
    const int v = layout.eliminated[i];
    EXPECT_EQ(layout.offset[v], expected);
    EXPECT_EQ(layout.eliminated_index[v], static_cast<int>(i));
    EXPECT_EQ(layout.reduced_index[v], -1);
    expected += problem.dim(v);
  }
  for (int v : {scene.ids.cameras[1], scene.ids.points[5]}) {
    EXPECT_EQ(layout.offset[v], -1);
    EXPECT_EQ(layout.reduced_index[v], -1);
    EXPECT_EQ(layout.eliminated_index[v], -1);
  }
}

TEST(ParameterLayoutTest, CamerasAddedAfterPointsStillComeFirst) {
  // Variables interleaved by id: point, camera, point, camera, point.
  Problem problem;
  const double x[9] = {0, 0, 0, 0, 0, -5, 500, 0, 0};
  const int p0 = problem.AddVariable(Manifold::kEuclidean, VariableRole::kPoint, x, 3);
  const int c0 = problem.AddVariable(Manifold::kBalCamera, VariableRole::kCamera, x, 9);
  const int p1 = problem.AddVariable(Manifold::kEuclidean, VariableRole::kPoint, x, 3);
  const int c1 = problem.AddVariable(Manifold::kBalCamera, VariableRole::kCamera, x, 9);
  const int p2 = problem.AddVariable(Manifold::kEuclidean, VariableRole::kPoint, x, 3);
  const ParameterLayout layout = MakeParameterLayout(problem, true);
  EXPECT_EQ(layout.reduced, (std::vector<int>{c0, c1}));
  EXPECT_EQ(layout.eliminated, (std::vector<int>{p0, p1, p2}));
  EXPECT_EQ(layout.offset[c0], 0);
  EXPECT_EQ(layout.offset[c1], 9);
  EXPECT_EQ(layout.offset[p0], 18);
  EXPECT_EQ(layout.offset[p1], 21);
  EXPECT_EQ(layout.offset[p2], 24);
  EXPECT_EQ(layout.num_reduced_params, 18);
  EXPECT_EQ(layout.num_params, 27);

  // Without elimination everything is reduced, in id order.
  const ParameterLayout flat = MakeParameterLayout(problem, false);
  EXPECT_EQ(flat.reduced, (std::vector<int>{p0, c0, p1, c1, p2}));
  EXPECT_TRUE(flat.eliminated.empty());
  EXPECT_EQ(flat.num_reduced_params, 27);
  EXPECT_EQ(flat.num_params, 27);
}

// A factor over two points: eliminating both would couple them, so both stay reduced.
class PointDifferenceFactor final : public Factor {
 public:
  PointDifferenceFactor(int a, int b) : Factor(3, {a, b}) {}
  bool Evaluate(const double* const* values, double* residual, double* const* jacobians) const override {
    for (int i = 0; i < 3; ++i) residual[i] = values[0][i] - values[1][i];
    if (jacobians != nullptr) {
      for (int j = 0; j < 2; ++j) {
        if (jacobians[j] == nullptr) continue;
        for (int i = 0; i < 9; ++i) jacobians[j][i] = (i % 4 == 0) ? (j == 0 ? 1.0 : -1.0) : 0.0;
      }
    }
    return true;
  }
};

TEST(ParameterLayoutTest, CoupledPointsAreKeptReduced) {
  Scene scene = MakeScene(3, 10, 5, RobustKernel());
  Problem& problem = scene.problem;
  const int a = scene.ids.points[2], b = scene.ids.points[7];
  problem.AddFactor(std::make_unique<PointDifferenceFactor>(a, b));
  const ParameterLayout layout = MakeParameterLayout(problem, true);
  std::vector<int> reduced = scene.ids.cameras;
  reduced.push_back(a);
  reduced.push_back(b);
  EXPECT_EQ(layout.reduced, reduced);
  EXPECT_EQ(layout.eliminated.size(), 8u);
  EXPECT_EQ(layout.eliminated_index[a], -1);
  EXPECT_EQ(layout.eliminated_index[b], -1);
  EXPECT_EQ(layout.num_reduced_params, 27 + 6);
}

struct ProductCase {
  const char* name;
  LossType loss;
  Robustification how;
  bool with_constants;
};

void PrintTo(const ProductCase& c, std::ostream* os) { *os << c.name; }

class BlockJacobianProductTest : public ::testing::TestWithParam<ProductCase> {};

TEST_P(BlockJacobianProductTest, ProductsMatchDenseJacobian) {
  const ProductCase& c = GetParam();
  Scene scene = MakeScene(5, 60, 11, RobustKernel{c.loss, 1.0});
  Problem& problem = scene.problem;
  if (c.with_constants) {
    problem.SetConstant(scene.ids.cameras[0], true);
    problem.SetConstant(scene.ids.cameras[3], true);
    problem.SetConstant(scene.ids.points[4], true);
  }
  const ParameterLayout layout = MakeParameterLayout(problem, true);
  BlockJacobian J(problem, layout);
  ASSERT_TRUE(J.Evaluate(problem, 1, c.how).ok());
  EXPECT_EQ(J.num_rows(), 2 * problem.num_factors());
  EXPECT_EQ(J.num_cols(), layout.num_params);
  const Eigen::MatrixXd dense = DenseJacobian(J);
  ASSERT_GT(dense.cwiseAbs().maxCoeff(), 0.0);

  // The blocks are the ones Problem::Linearize returns for each factor.
  for (int f = 0; f < problem.num_factors(); ++f) {
    double r[2];
    double jc[18], jp[6];
    double* jac[2] = {jc, jp};
    ASSERT_TRUE(problem.Linearize(f, r, jac, nullptr, c.how));
    EXPECT_EQ(r[0], J.residuals()[J.row_offset(f)]);
    EXPECT_EQ(r[1], J.residuals()[J.row_offset(f) + 1]);
    for (int s = 0; s < 2; ++s) {
      const double* block = J.slot_block(f, s);
      if (block == nullptr) continue;
      for (int i = 0; i < 2 * J.slot_dim(f, s); ++i) ASSERT_EQ(block[i], jac[s][i]) << "factor " << f;
    }
  }

  const Eigen::VectorXd x = RandomVector(J.num_cols(), 1);
  const Eigen::VectorXd y = RandomVector(J.num_rows(), 2);
  const Eigen::VectorXd Jx = dense * x;
  const Eigen::VectorXd JTy = dense.transpose() * y;
  const Eigen::VectorXd diag = dense.colwise().squaredNorm().transpose();
  for (int threads : {1, 2, 3}) {
    SCOPED_TRACE(threads);
    Eigen::VectorXd got;
    J.Multiply(x, &got, threads);
    // Summation order differs from the dense product only by rounding.
    EXPECT_LT(RelativeError(got, Jx), 1e-13);
    J.TransposeMultiply(y, &got, threads);
    EXPECT_LT(RelativeError(got, JTy), 1e-13);
    J.ColumnSquaredNorms(&got, threads);
    ASSERT_EQ(got.size(), diag.size());
    for (int i = 0; i < diag.size(); ++i) {
      EXPECT_NEAR(got[i], diag[i], 1e-13 * diag[i]) << "column " << i;
      EXPECT_GT(got[i], 0.0) << "column " << i;
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Cases, BlockJacobianProductTest,
                         ::testing::Values(ProductCase{"plain", LossType::kNone, Robustification::kSqrtCost, false},
                                           ProductCase{"constants", LossType::kNone, Robustification::kSqrtCost, true},
                                           ProductCase{"pseudo_huber_sqrt", LossType::kPseudoHuber,
                                                       Robustification::kSqrtCost, true},
                                           ProductCase{"pseudo_huber_irls", LossType::kPseudoHuber,
                                                       Robustification::kIrls, false}),
                         [](const ::testing::TestParamInfo<ProductCase>& test_info) { return test_info.param.name; });

TEST(BlockJacobianTest, ProductsAreDeterministicPerThreadCount) {
  Scene scene = MakeScene(6, 150, 13, RobustKernel{LossType::kPseudoHuber, 1.0});
  const ParameterLayout layout = MakeParameterLayout(scene.problem, true);
  BlockJacobian J(scene.problem, layout);
  ASSERT_TRUE(J.Evaluate(scene.problem, 2).ok());
  const Eigen::VectorXd x = RandomVector(J.num_cols(), 3);
  const Eigen::VectorXd y = RandomVector(J.num_rows(), 4);
  Eigen::VectorXd a, b;
  J.TransposeMultiply(y, &a, 2);
  J.TransposeMultiply(y, &b, 2);
  EXPECT_TRUE(a == b);
  J.ColumnSquaredNorms(&a, 2);
  J.ColumnSquaredNorms(&b, 2);
  EXPECT_TRUE(a == b);
  J.Multiply(x, &a, 2);
  J.Multiply(x, &b, 2);
  EXPECT_TRUE(a == b);
  // Multiply has no reduction across factors: identical for any thread count.
  J.Multiply(x, &b, 1);
  EXPECT_TRUE(a == b);

  // Evaluate with 1 and 2 threads fills the same values.
  BlockJacobian J1(scene.problem, layout);
  ASSERT_TRUE(J1.Evaluate(scene.problem, 1).ok());
  EXPECT_TRUE(J1.residuals() == J.residuals());
  J1.Multiply(x, &b, 1);
  EXPECT_TRUE(a == b);
}

TEST(BlockJacobianTest, EvaluateNamesTheFailingFactor) {
  Scene scene = MakeScene(3, 10, 17, RobustKernel());
  Problem& problem = scene.problem;
  // A non-finite point makes every residual of point 4 undefined.
  double* point = problem.mutable_values(scene.ids.points[4]);
  point[1] = std::numeric_limits<double>::quiet_NaN();

  const ParameterLayout layout = MakeParameterLayout(problem, true);
  BlockJacobian J(problem, layout);
  const Status status = J.Evaluate(problem, 2);
  ASSERT_FALSE(status.ok());
  EXPECT_EQ(status.code(), Status::Code::kNumerical);
  EXPECT_NE(status.message().find("point 4"), std::string::npos) << status.message();
}

}  // namespace
}  // namespace rise
