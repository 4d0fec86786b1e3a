// SPDX-License-Identifier: BSD-3-Clause
#include "rise/solve/covariance.h"

#include <algorithm>
#include <string>
#include <vector>

#include <Eigen/Dense>
#include <gtest/gtest.h>

#include "rise/io/bal.h"
#include "rise/io/pose_graph.h"
#include "rise/io/synthetic_bal.h"
#include "rise/linear/block_jacobian.h"
#include "rise/model/problem.h"
#include "rise/solve/batch_solvers.h"
#include "rise/solve/ceres_reference.h"
#include "testing/datasets.h"

namespace rise {
namespace {

RobustKernel PseudoHuber(double b) {
  RobustKernel k;
  k.type = LossType::kPseudoHuber;
  k.scale = b;
  return k;
}

// J^T J built column by column from J e_j (the solvers' own products), and
// its inverse or pseudo-inverse: the reference on small problems.
Eigen::MatrixXd DenseInformation(const Problem& problem, ParameterLayout* layout) {
  *layout = MakeParameterLayout(problem, false);
  BlockJacobian J(problem, *layout);
  EXPECT_TRUE(J.Evaluate(problem, 1, Robustification::kIrls).ok());
  const int n = layout->num_params;
  Eigen::MatrixXd dense(J.num_rows(), n);
  Eigen::VectorXd e = Eigen::VectorXd::Zero(n), column;
  for (int j = 0; j < n; ++j) {
    e[j] = 1.0;
    J.Multiply(e, &column, 1);
    dense.col(j) = column;
    e[j] = 0.0;
  }
  return dense.transpose() * dense;
}

double RelativeDifference(const Eigen::MatrixXd& a, const Eigen::MatrixXd& reference) {
  return (a - reference).norm() / reference.norm();
}

double WorstRelativeDifference(const std::vector<Eigen::MatrixXd>& a, const std::vector<Eigen::MatrixXd>& reference) {
  EXPECT_EQ(a.size(), reference.size());
  double worst = 0.0;
  for (size_t i = 0; i < std::min(a.size(), reference.size()); ++i) {
    worst = std::max(worst, RelativeDifference(a[i], reference[i]));
  }
  return worst;
}

// A solved synthetic scene with outliers under pseudo-Huber, so the kernel's
// weights matter; `constant` cameras held.
void SolvedSyntheticBa(int cameras, int points, const std::vector<int>& constant, Problem* problem) {
  SyntheticBalOptions so;
  so.num_cameras = cameras;
  so.num_points = points;
  const SyntheticBal scene = MakeSyntheticBal(so);
  const BalProblemIds ids = AddBalToProblem(scene.problem, PseudoHuber(1.0), problem);
  for (int c : constant) problem->SetConstant(ids.cameras[c], true);
  DogLegOptions o;
  const Summary s = SolveDogLeg(o, problem);
  ASSERT_TRUE(s.IsSolutionUsable()) << s.message;
}

TEST(CovarianceTest, BlocksEqualTheDenseInverseWithTwoCamerasHeld) {
  Problem problem;
  SolvedSyntheticBa(8, 120, {0, 1}, &problem);
  Result<Covariance> c = ComputeCovariance(problem, {});
  ASSERT_TRUE(c.ok()) << c.status().message();
  ParameterLayout layout;
  const Eigen::MatrixXd inverse = DenseInformation(problem, &layout).inverse();
  ASSERT_EQ(c->variables, CovarianceVariables(problem));
  EXPECT_EQ(c->variables.size(), 6u + 120u);
  EXPECT_EQ(c->num_parameters, layout.num_params);
  for (size_t i = 0; i < c->variables.size(); ++i) {
    const int v = c->variables[i];
    const Eigen::MatrixXd expected = inverse.block(layout.offset[v], layout.offset[v], problem.dim(v), problem.dim(v));
    EXPECT_LE(RelativeDifference(c->blocks[i], expected), 1e-9) << problem.VariableName(v);
  }
}

TEST(CovarianceTest, AgreesWithCeresCovarianceOnASyntheticScene) {
  Problem problem;
  SolvedSyntheticBa(8, 120, {0, 1}, &problem);
  const std::vector<int> variables = CovarianceVariables(problem);
  Result<Covariance> c = ComputeCovariance(problem, variables);
  ASSERT_TRUE(c.ok()) << c.status().message();
  Result<std::vector<Eigen::MatrixXd>> ceres = CovarianceWithCeres(problem, variables, false);
  ASSERT_TRUE(ceres.ok()) << ceres.status().message();
  EXPECT_LE(WorstRelativeDifference(c->blocks, *ceres), 1e-6);
}

TEST(CovarianceTest, AFreeGaugeIsAnErrorThatSaysHowToFixIt) {
  Problem problem;
  SolvedSyntheticBa(6, 60, {0}, &problem);  // one camera held: the scale is still free.
  Result<Covariance> c = ComputeCovariance(problem, {});
  ASSERT_FALSE(c.ok());
  EXPECT_EQ(c.status().code(), Status::Code::kNumerical);
  const std::string& m = c.status().message();
  EXPECT_NE(m.find("rank deficient"), std::string::npos) << m;
  EXPECT_TRUE(m.find(" in camera ") != std::string::npos || m.find(" in point ") != std::string::npos) << m;
  EXPECT_NE(m.find("two cameras"), std::string::npos) << m;
}

TEST(CovarianceTest, MinimumNormGaugeIsThePseudoInverse) {
  Problem problem;
  SolvedSyntheticBa(6, 60, {}, &problem);  // the 7-DoF gauge is free.
  CovarianceOptions o;
  o.gauge = CovarianceGauge::kMinimumNorm;
  const std::vector<int> variables = CovarianceVariables(problem);
  Result<Covariance> c = ComputeCovariance(problem, variables, o);
  ASSERT_TRUE(c.ok()) << c.status().message();
  EXPECT_EQ(c->gauge, "minimum norm");
  ParameterLayout layout;
  const Eigen::MatrixXd H = DenseInformation(problem, &layout);
  // The null space of BA's information: seven directions (a similarity).
  // An eigendecomposition (H is symmetric), not Eigen's SVD: this binary links Ceres's
  // covariance code, whose SVD instantiations are built without the
  // sanitizers, and a second instantiation here would be merged with them.
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(H);
  const Eigen::VectorXd sigma = eig.eigenvalues().reverse();
  const Eigen::MatrixXd vectors = eig.eigenvectors().rowwise().reverse();
  int rank = 0;
  for (int i = 0; i < sigma.size(); ++i) rank += sigma[i] > 1e-10 * sigma[0];
  EXPECT_EQ(rank, layout.num_params - 7);
  // A pseudo-inverse is only as accurate as the gap between the kept spectrum
  // and the null space allows: about n eps kappa for kappa = sigma_max /
  // sigma_min kept (1.4e8 here, from BAL's mix of radians, focal pixels and
  // distortion), whichever algorithm computes it.
  const double tolerance = layout.num_params * 1e-16 * sigma[0] / sigma[rank - 1];
  EXPECT_LT(tolerance, 1e-5);
  const Eigen::MatrixXd U = vectors.leftCols(rank);
  const Eigen::MatrixXd pinv = U * sigma.head(rank).cwiseInverse().asDiagonal() * U.transpose();
  for (size_t i = 0; i < variables.size(); ++i) {
    const int v = variables[i];
    const Eigen::MatrixXd expected = pinv.block(layout.offset[v], layout.offset[v], problem.dim(v), problem.dim(v));
    EXPECT_LE(RelativeDifference(c->blocks[i], expected), tolerance) << problem.VariableName(v);
  }
  Result<std::vector<Eigen::MatrixXd>> ceres = CovarianceWithCeres(problem, variables, true);
  ASSERT_TRUE(ceres.ok()) << ceres.status().message();
  EXPECT_LE(WorstRelativeDifference(c->blocks, *ceres), tolerance);
}

TEST(CovarianceTest, BadRequestsAreErrorsNotAborts) {
  Problem problem;
  SolvedSyntheticBa(4, 30, {0, 1}, &problem);
  EXPECT_EQ(ComputeCovariance(problem, {0}).status().code(), Status::Code::kInvalidArgument);  // held constant.
  EXPECT_EQ(ComputeCovariance(problem, {-1}).status().code(), Status::Code::kInvalidArgument);
  EXPECT_EQ(ComputeCovariance(problem, {problem.num_variables()}).status().code(), Status::Code::kInvalidArgument);
  const double lonely[3] = {0.0, 0.0, 0.0};
  const int unobserved = problem.AddVariable(Manifold::kEuclidean, VariableRole::kPoint, lonely, 3);
  Result<Covariance> c = ComputeCovariance(problem, {unobserved});
  ASSERT_FALSE(c.ok());
  EXPECT_NE(c.status().message().find("no factor"), std::string::npos) << c.status().message();
  // A variable no factor touches does not spoil the others.
  EXPECT_TRUE(ComputeCovariance(problem, {}).ok());
  CovarianceOptions small;
  small.gauge = CovarianceGauge::kMinimumNorm;
  small.max_dense_parameters = 10;
  EXPECT_EQ(ComputeCovariance(problem, {}, small).status().code(), Status::Code::kInvalidArgument);
  CovarianceOptions bad;
  bad.min_reciprocal_condition = -1.0;
  EXPECT_EQ(ComputeCovariance(problem, {}, bad).status().code(), Status::Code::kInvalidArgument);
}

TEST(CovarianceTest, DubrovnikThreeSevenEqualsTheDenseInverse) {
  RISE_REQUIRE_DATASET(path, "bal/gtsam/dubrovnik-3-7-pre.txt");
  Result<BalProblem> bal = ReadBal(path);
  ASSERT_TRUE(bal.ok()) << bal.status().message();
  // Two of the three cameras held: with all free the 48 parameters outnumber
  // the residuals, and the minimum-norm inverse has a condition of 8e11.
  Problem problem;
  const BalProblemIds ids = AddBalToProblem(*bal, RobustKernel(), &problem);
  problem.SetConstant(ids.cameras[0], true);
  problem.SetConstant(ids.cameras[1], true);
  Result<Covariance> c = ComputeCovariance(problem, {});
  ASSERT_TRUE(c.ok()) << c.status().message();
  EXPECT_EQ(c->gauge, "constant variables");
  ASSERT_EQ(c->variables.size(), 1u + bal->num_points());
  ParameterLayout layout;
  const Eigen::MatrixXd inverse = DenseInformation(problem, &layout).inverse();
  for (size_t i = 0; i < c->variables.size(); ++i) {
    const int v = c->variables[i];
    const Eigen::MatrixXd expected = inverse.block(layout.offset[v], layout.offset[v], problem.dim(v), problem.dim(v));
    EXPECT_LE(RelativeDifference(c->blocks[i], expected), 1e-9) << problem.VariableName(v);
  }
}

TEST(CovarianceTest, LadybugShrinkAgreesWithCeres) {
  RISE_REQUIRE_DATASET(path, "bal/ladybug/bal-ladybug-problem-49-7776-pre-shrink-1800.txt");
  Result<BalProblem> bal = ReadBal(path);
  ASSERT_TRUE(bal.ok()) << bal.status().message();
  Problem problem;
  const BalProblemIds ids = AddBalToProblem(*bal, PseudoHuber(1.0), &problem);
  problem.SetConstant(ids.cameras[0], true);
  problem.SetConstant(ids.cameras[1], true);
  DogLegOptions o;
  o.settings.num_threads = 2;
  ASSERT_TRUE(SolveDogLeg(o, &problem).IsSolutionUsable());
  const std::vector<int> variables = CovarianceVariables(problem);
  Result<Covariance> c = ComputeCovariance(problem, variables);
  ASSERT_TRUE(c.ok()) << c.status().message();
  Result<std::vector<Eigen::MatrixXd>> ceres = CovarianceWithCeres(problem, variables, false, 2);
  ASSERT_TRUE(ceres.ok()) << ceres.status().message();
  EXPECT_LE(WorstRelativeDifference(c->blocks, *ceres), 1e-6);
}

TEST(CovarianceTest, PoseGraphWithPoseZeroHeldAgreesWithCeres) {
  RISE_REQUIRE_DATASET(path, "posegraph/parking-garage.g2o");
  Result<PoseGraph> graph = ReadPoseGraph(path);
  ASSERT_TRUE(graph.ok()) << graph.status().message();
  Problem problem;
  const PoseGraphIds ids = AddPoseGraphToProblem(*graph, RobustKernel(), &problem);
  problem.SetConstant(ids.poses[0], true);
  const std::vector<int> variables = CovarianceVariables(problem);
  Result<Covariance> c = ComputeCovariance(problem, variables);
  ASSERT_TRUE(c.ok()) << c.status().message();
  EXPECT_EQ(c->variables.size(), ids.poses.size() - 1);
  Result<std::vector<Eigen::MatrixXd>> ceres = CovarianceWithCeres(problem, variables, false, 2);
  ASSERT_TRUE(ceres.ok()) << ceres.status().message();
  EXPECT_LE(WorstRelativeDifference(c->blocks, *ceres), 1e-6);
}

}  // namespace
}  // namespace rise
