// SPDX-License-Identifier: BSD-3-Clause
// The linear solvers (LinearSolverType::kSchur on its dense and CHOLMOD
// paths, kSparseQr) against a dense solve of (J^T J + diag(D)) x = -J^T r
// built from the BlockJacobian's blocks, on small synthetic BA problems with
// and without constant variables; determinism per thread count; rank
// deficiency (a point seen once, D = 0) reported as a Status, never NaN.
#include "rise/linear/linear_solver.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <ostream>
#include <string>
#include <tuple>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <gtest/gtest.h>

#include "rise/io/bal.h"
#include "rise/io/synthetic_bal.h"
#include "rise/linear/block_jacobian.h"
#include "rise/model/problem.h"

namespace rise {
namespace {

struct Scene {
  Problem problem;
  BalProblemIds ids;
};

// `single_view_point` >= 0 keeps only the first observation of that point.
Scene MakeScene(int num_cameras, int num_points, std::uint64_t seed, const RobustKernel& kernel,
                int single_view_point = -1) {
  SyntheticBalOptions options;
  options.num_cameras = num_cameras;
  options.num_points = num_points;
  options.seed = seed;
  SyntheticBal bal = MakeSyntheticBal(options);
  if (single_view_point >= 0) {
    std::vector<BalObservation> kept;
    bool seen = false;
    for (const BalObservation& o : bal.problem.observations) {
      if (o.point == single_view_point) {
        if (seen) continue;
        seen = true;
      }
      kept.push_back(o);
    }
    bal.problem.observations = kept;
  }
  Scene scene;
  scene.ids = AddBalToProblem(bal.problem, kernel, &scene.problem);
  return scene;
}

using MatrixXld = Eigen::Matrix<long double, Eigen::Dynamic, Eigen::Dynamic>;
using VectorXld = Eigen::Matrix<long double, Eigen::Dynamic, 1>;

// J assembled densely from the BlockJacobian's row blocks.
Eigen::MatrixXd DenseJacobian(const BlockJacobian& J) {
  Eigen::MatrixXd dense = Eigen::MatrixXd::Zero(J.num_rows(), J.num_cols());
  for (int f = 0; f < J.num_factors(); ++f) {
    for (int s = 0; s < J.num_slots(f); ++s) {
      const double* block = J.slot_block(f, s);
      if (block == nullptr) continue;
      const int k = J.residual_dim(f), d = J.slot_dim(f, s);
      dense.block(J.row_offset(f), J.slot_col(f, s), k, d) +=
          Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(block, k, d);
    }
  }
  return dense;
}

// The reference step: dense Cholesky of J^T J + diag(D) in long double, so
// that its own rounding (~1e-19 cond) is far below the tolerance under test.
Eigen::VectorXd DenseStep(const BlockJacobian& J, const Eigen::VectorXd& D) {
  const MatrixXld Jl = DenseJacobian(J).cast<long double>();
  MatrixXld A = Jl.transpose() * Jl;
  A.diagonal() += D.cast<long double>();
  const VectorXld b = -(Jl.transpose() * J.residuals().cast<long double>());
  Eigen::LLT<MatrixXld> llt(A);
  EXPECT_EQ(llt.info(), Eigen::Success);
  return llt.solve(b).cast<double>();
}

double RelativeError(const Eigen::VectorXd& got, const Eigen::VectorXd& want) {
  return (got - want).norm() / want.norm();
}

enum class SolverKind { kSchurDense, kSchurCholmod, kSparseQr };
const char* SolverKindName(SolverKind kind) {
  switch (kind) {
    case SolverKind::kSchurDense: return "SchurDense";
    case SolverKind::kSchurCholmod: return "SchurCholmod";
    case SolverKind::kSparseQr: return "SparseQr";
  }
  return "?";
}

void PrintTo(SolverKind kind, std::ostream* os) { *os << SolverKindName(kind); }

LinearSolverOptions SolverOptions(SolverKind kind, int threads) {
  LinearSolverOptions options;
  options.num_threads = threads;
  options.type = kind == SolverKind::kSparseQr ? LinearSolverType::kSparseQr : LinearSolverType::kSchur;
  if (kind == SolverKind::kSchurCholmod) options.dense_threshold = 0;  // Forces the CHOLMOD path.
  return options;
}

enum class Damping { kRelative1e8, kIdentity1e2 };

// D = 1e-8 diag(J^T J) (the GN regularization) or D = 1e-2 I (LM-like damping).
Eigen::VectorXd MakeD(Damping damping, const BlockJacobian& J) {
  if (damping == Damping::kIdentity1e2) return Eigen::VectorXd::Constant(J.num_cols(), 1e-2);
  Eigen::VectorXd diag;
  J.ColumnSquaredNorms(&diag, 1);
  return 1e-8 * diag;
}

struct SceneCase {
  const char* name;
  bool with_constants;
  LossType loss;
};
void PrintTo(const SceneCase& c, std::ostream* os) { *os << c.name; }
void PrintTo(Damping d, std::ostream* os) { *os << (d == Damping::kRelative1e8 ? "1e-8 diag" : "1e-2 I"); }

class LinearSolverStepTest
    : public ::testing::TestWithParam<std::tuple<SolverKind, Damping, SceneCase>> {};

// The step of every solver agrees with the dense solve. Tolerance: 1e-8
// relative. With D = 1e-8 diag(J^T J) and the 7 gauge freedoms of free BA,
// cond(J^T J + D) reaches ~1e8 in the unscaled variables, so double-precision
// solvers are accurate to ~cond * eps ~ 1e-8 at worst. Measured (GCC 12,
// Release): 3e-11 .. 7e-11 free, 4e-13 with constants, SPQR 1e-14 .. 2e-11.
TEST_P(LinearSolverStepTest, MatchesDenseNormalEquations) {
  const auto [kind, damping, scene_case] = GetParam();
  Scene scene = MakeScene(4, 40, 21, RobustKernel{scene_case.loss, 1.0});
  Problem& problem = scene.problem;
  if (scene_case.with_constants) {
    problem.SetConstant(scene.ids.cameras[0], true);
    problem.SetConstant(scene.ids.cameras[2], true);
    problem.SetConstant(scene.ids.points[3], true);
  }
  const ParameterLayout layout = MakeParameterLayout(problem, kind != SolverKind::kSparseQr);
  BlockJacobian J(problem, layout);
  ASSERT_TRUE(J.Evaluate(problem, 1, Robustification::kIrls).ok());
  const Eigen::VectorXd D = MakeD(damping, J);
  const Eigen::VectorXd want = DenseStep(J, D);
  ASSERT_TRUE(want.allFinite());

  auto solver = MakeLinearSolver(problem, layout, SolverOptions(kind, 1));
  Eigen::VectorXd got;
  const Status status = solver->Solve(J, D, &got);
  ASSERT_TRUE(status.ok()) << status.message();
  ASSERT_EQ(got.size(), want.size());
  EXPECT_LT(RelativeError(got, want), 1e-8) << "solver " << solver->name();

  // A second Solve reuses the analyzed structure; with the other damping it
  // must still match (values refilled, not stale).
  const Eigen::VectorXd D2 = MakeD(damping == Damping::kIdentity1e2 ? Damping::kRelative1e8 : Damping::kIdentity1e2, J);
  ASSERT_TRUE(solver->Solve(J, D2, &got).ok());
  EXPECT_LT(RelativeError(got, DenseStep(J, D2)), 1e-8) << "second solve, solver " << solver->name();
}

INSTANTIATE_TEST_SUITE_P(
    Solvers, LinearSolverStepTest,
    ::testing::Combine(::testing::Values(SolverKind::kSchurDense, SolverKind::kSchurCholmod, SolverKind::kSparseQr),
                       ::testing::Values(Damping::kRelative1e8, Damping::kIdentity1e2),
                       ::testing::Values(SceneCase{"free", false, LossType::kNone},
                                         SceneCase{"constants", true, LossType::kNone},
                                         SceneCase{"pseudo_huber", false, LossType::kPseudoHuber})),
    [](const auto& test_info) {
      return std::string(SolverKindName(std::get<0>(test_info.param))) +
             (std::get<1>(test_info.param) == Damping::kRelative1e8 ? "_D1e8diag_" : "_D1e2I_") +
             std::get<2>(test_info.param).name;
    });

// Gauge fixed by two constant cameras: J has full column rank, D = 0 works
// and every solver gives the undamped Gauss-Newton step.
TEST(LinearSolverTest, UndampedStepWhenGaugeIsFixed) {
  Scene scene = MakeScene(5, 50, 23, RobustKernel());
  scene.problem.SetConstant(scene.ids.cameras[0], true);
  scene.problem.SetConstant(scene.ids.cameras[1], true);
  for (SolverKind kind : {SolverKind::kSchurDense, SolverKind::kSchurCholmod, SolverKind::kSparseQr}) {
    SCOPED_TRACE(SolverKindName(kind));
    const ParameterLayout layout = MakeParameterLayout(scene.problem, kind != SolverKind::kSparseQr);
    BlockJacobian J(scene.problem, layout);
    ASSERT_TRUE(J.Evaluate(scene.problem, 1).ok());
    const Eigen::VectorXd D = Eigen::VectorXd::Zero(J.num_cols());
    auto solver = MakeLinearSolver(scene.problem, layout, SolverOptions(kind, 1));
    Eigen::VectorXd got;
    const Status status = solver->Solve(J, D, &got);
    ASSERT_TRUE(status.ok()) << status.message();
    EXPECT_LT(RelativeError(got, DenseStep(J, D)), 1e-8);
  }
}

// Schur with CHOLMOD and SPQR solve the same system by different routes
// (STYLE.md: "Schur against SPQR"); the same points ordering is not needed
// since both return the step in the layout's order.
TEST(LinearSolverTest, SchurAgreesWithSparseQr) {
  Scene scene = MakeScene(6, 80, 29, RobustKernel{LossType::kPseudoHuber, 1.0});
  const ParameterLayout layout = MakeParameterLayout(scene.problem, true);
  BlockJacobian J(scene.problem, layout);
  ASSERT_TRUE(J.Evaluate(scene.problem, 1).ok());
  const Eigen::VectorXd D = MakeD(Damping::kRelative1e8, J);
  Eigen::VectorXd schur, qr;
  ASSERT_TRUE(MakeLinearSolver(scene.problem, layout, SolverOptions(SolverKind::kSchurCholmod, 1))
                  ->Solve(J, D, &schur)
                  .ok());
  ASSERT_TRUE(
      MakeLinearSolver(scene.problem, layout, SolverOptions(SolverKind::kSparseQr, 1))->Solve(J, D, &qr).ok());
  EXPECT_LT(RelativeError(schur, qr), 1e-8);
}

class LinearSolverThreadsTest : public ::testing::TestWithParam<std::tuple<SolverKind, bool>> {};

// Enough points and cameras that ParallelFor really splits the work. 1 vs 2
// threads differ only in the order per-thread partial sums are added (~1e-16
// relative in S and the right-hand side), amplified by the conditioning:
// with the gauge fixed by two constant cameras, cond ~1e4 and 1e-10 holds
// with margin; with the 7 gauge freedoms held only by D = 1e-8 diag it is
// ~1e8 (measured difference 1.1e-10), so there the bound is cond * eps = 1e-8.
TEST_P(LinearSolverThreadsTest, DeterministicPerThreadCount) {
  const auto [kind, fix_gauge] = GetParam();
  Scene scene = MakeScene(8, 200, 31, RobustKernel{LossType::kPseudoHuber, 1.0});
  scene.problem.SetConstant(scene.ids.cameras[5], true);
  if (fix_gauge) scene.problem.SetConstant(scene.ids.cameras[2], true);
  const ParameterLayout layout = MakeParameterLayout(scene.problem, true);
  BlockJacobian J(scene.problem, layout);
  ASSERT_TRUE(J.Evaluate(scene.problem, 2).ok());
  const Eigen::VectorXd D = MakeD(Damping::kRelative1e8, J);

  auto solve = [&](int threads) {
    auto solver = MakeLinearSolver(scene.problem, layout, SolverOptions(kind, threads));
    Eigen::VectorXd x;
    const Status status = solver->Solve(J, D, &x);
    EXPECT_TRUE(status.ok()) << status.message();
    return x;
  };
  const Eigen::VectorXd a = solve(2);
  const Eigen::VectorXd b = solve(2);
  ASSERT_EQ(a.size(), layout.num_params);
  EXPECT_TRUE(a == b) << "two runs with 2 threads differ by " << (a - b).cwiseAbs().maxCoeff();
  const Eigen::VectorXd c = solve(1);
  // Only the summation order of the per-thread partial sums differs.
  EXPECT_LT(RelativeError(c, a), fix_gauge ? 1e-10 : 1e-8);
  const Eigen::VectorXd d = solve(1);
  EXPECT_TRUE(c == d);
}

INSTANTIATE_TEST_SUITE_P(Schur, LinearSolverThreadsTest,
                         ::testing::Combine(::testing::Values(SolverKind::kSchurDense, SolverKind::kSchurCholmod),
                                            ::testing::Bool()),
                         [](const auto& test_info) {
                           return std::string(SolverKindName(std::get<0>(test_info.param))) +
                                  (std::get<1>(test_info.param) ? "_gauge_fixed" : "_gauge_free");
                         });

// A point seen once has a rank-2 3x3 block J_e^T J_e: with D = 0 the system is
// singular. The Schur solver must say so (naming the point), whatever the
// sign of the rounding in the last Cholesky pivot, and never return NaN.
// (Points 0, 6, 21 and 24 of this scene leave the last pivot tiny but
// positive; the solver's relative pivot test must still catch them.)
class RankDeficientPointTest : public ::testing::TestWithParam<std::tuple<SolverKind, int>> {};

TEST_P(RankDeficientPointTest, SingleObservationPointIsReported) {
  const auto [kind, point] = GetParam();
  Scene scene = MakeScene(4, 30, 37, RobustKernel(), point);
  ASSERT_EQ(scene.problem.factors_of(scene.ids.points[point]).size(), 1u);
  // Two constant cameras fix the gauge: the point is the only deficiency.
  scene.problem.SetConstant(scene.ids.cameras[0], true);
  scene.problem.SetConstant(scene.ids.cameras[1], true);
  const ParameterLayout layout = MakeParameterLayout(scene.problem, true);
  BlockJacobian J(scene.problem, layout);
  ASSERT_TRUE(J.Evaluate(scene.problem, 1).ok());
  const Eigen::VectorXd D = Eigen::VectorXd::Zero(J.num_cols());
  auto solver = MakeLinearSolver(scene.problem, layout, SolverOptions(kind, 1));
  Eigen::VectorXd x;
  const Status status = solver->Solve(J, D, &x);
  if (status.ok()) {
    EXPECT_TRUE(x.allFinite()) << "NaN or inf step";
  }
  ASSERT_FALSE(status.ok()) << "singular system solved; step max |x| = "
                            << (x.size() ? x.cwiseAbs().maxCoeff() : 0.0);
  EXPECT_EQ(status.code(), Status::Code::kNumerical);
  EXPECT_NE(status.message().find("rank deficient"), std::string::npos) << status.message();
  EXPECT_NE(status.message().find("point " + std::to_string(point)), std::string::npos) << status.message();
}

INSTANTIATE_TEST_SUITE_P(Schur, RankDeficientPointTest,
                         ::testing::Combine(::testing::Values(SolverKind::kSchurDense, SolverKind::kSchurCholmod),
                                            ::testing::Range(0, 30, 3)),
                         [](const auto& test_info) {
                           return std::string(SolverKindName(std::get<0>(test_info.param))) + "_point" +
                                  std::to_string(std::get<1>(test_info.param));
                         });

// The same with the gauge free as well (all of D = 0): still a Status, no NaN,
// and the point is eliminated first so it is the one named (point 7's pivot is
// tiny but positive, as above).
TEST(LinearSolverTest, SingleObservationPointWithFreeGauge) {
  Scene scene = MakeScene(4, 30, 37, RobustKernel(), 7);
  for (SolverKind kind : {SolverKind::kSchurDense, SolverKind::kSchurCholmod}) {
    SCOPED_TRACE(SolverKindName(kind));
    const ParameterLayout layout = MakeParameterLayout(scene.problem, true);
    BlockJacobian J(scene.problem, layout);
    ASSERT_TRUE(J.Evaluate(scene.problem, 1).ok());
    auto solver = MakeLinearSolver(scene.problem, layout, SolverOptions(kind, 1));
    Eigen::VectorXd x;
    const Status status = solver->Solve(J, Eigen::VectorXd::Zero(J.num_cols()), &x);
    ASSERT_FALSE(status.ok());
    EXPECT_NE(status.message().find("point 7"), std::string::npos) << status.message();
    EXPECT_NE(status.message().find("rank deficient"), std::string::npos) << status.message();
  }
}

// SPQR detects the same deficiency through the numerical rank of [J; sqrt(D)].
TEST(LinearSolverTest, SparseQrReportsRankDeficiency) {
  Scene scene = MakeScene(4, 30, 37, RobustKernel(), 7);
  scene.problem.SetConstant(scene.ids.cameras[0], true);
  scene.problem.SetConstant(scene.ids.cameras[1], true);
  const ParameterLayout layout = MakeParameterLayout(scene.problem, false);
  BlockJacobian J(scene.problem, layout);
  ASSERT_TRUE(J.Evaluate(scene.problem, 1).ok());
  auto solver = MakeLinearSolver(scene.problem, layout, SolverOptions(SolverKind::kSparseQr, 1));
  Eigen::VectorXd x;
  const Status status = solver->Solve(J, Eigen::VectorXd::Zero(J.num_cols()), &x);
  ASSERT_FALSE(status.ok());
  EXPECT_NE(status.message().find("rank deficient"), std::string::npos) << status.message();
}

}  // namespace
}  // namespace rise
