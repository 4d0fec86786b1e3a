// SPDX-License-Identifier: BSD-3-Clause
// Degenerate real data (skipped when the shared datasets are absent):
//  - dubrovnik-1-1: one camera, one point, one observation (under-determined):
//    dog-leg still returns a usable, finite estimate with a structure warning;
//    with the regularization off, the GN step is reported rank deficient and
//    the estimate is left bitwise unchanged;
//  - dubrovnik-3-7: tiny but well posed: dog-leg, GN and LM converge;
//  - ladybug-49: the 31 observations whose point starts behind its camera keep
//    BAL's projection residual (never zeroed) through a dog-leg solve.
#include <cmath>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <gtest/gtest.h>

#include "rise/core/camera.h"
#include "rise/core/so3.h"
#include "rise/io/bal.h"
#include "rise/model/problem.h"
#include "rise/solve/batch_solvers.h"
#include "testing/datasets.h"

namespace rise {
namespace {

constexpr int kThreads = 2;

bool AllFinite(const std::vector<double>& v) {
  for (double x : v) {
    if (!std::isfinite(x)) return false;
  }
  return true;
}

bool AnyWarningContains(const Summary& s, const std::string& text) {
  for (const std::string& w : s.warnings) {
    if (w.find(text) != std::string::npos) return true;
  }
  return false;
}

// P = R X + t for observation o at the problem's current estimate.
Eigen::Vector3d CameraPoint(const Problem& problem, const BalProblemIds& ids, const BalObservation& o) {
  const double* cam = problem.values(ids.cameras[o.camera]);
  const double* X = problem.values(ids.points[o.point]);
  return AngleAxisToRotationMatrix(Eigen::Map<const Eigen::Vector3d>(cam)) * Eigen::Map<const Eigen::Vector3d>(X) +
         Eigen::Map<const Eigen::Vector3d>(cam + 3);
}

TEST(DegeneracyTest, SingleObservationDogLegWarnsAndStaysFinite) {
  RISE_REQUIRE_DATASET(path, "bal/gtsam/dubrovnik-1-1-pre.txt");
  Result<BalProblem> bal = ReadBal(path);
  ASSERT_TRUE(bal.ok()) << bal.status().message();
  ASSERT_EQ(bal->num_cameras(), 1);
  ASSERT_EQ(bal->num_points(), 1);
  ASSERT_EQ(bal->num_observations(), 1);
  Problem problem;
  AddBalToProblem(*bal, RobustKernel{LossType::kPseudoHuber, 1.0}, &problem);

  DogLegOptions options;
  options.settings.num_threads = kThreads;
  const Summary s = SolveDogLeg(options, &problem);
  SCOPED_TRACE(s.BriefReport());
  EXPECT_TRUE(s.IsSolutionUsable());
  EXPECT_TRUE(AllFinite(problem.parameters()));
  EXPECT_TRUE(std::isfinite(s.final_cost));
  EXPECT_LE(s.final_cost, s.initial_cost);
  EXPECT_TRUE(AnyWarningContains(s, "fewer than 2 observations")) << "warnings: " << s.warnings.size();
}

TEST(DegeneracyTest, SingleObservationWithoutRegularizationIsRankDeficient) {
  RISE_REQUIRE_DATASET(path, "bal/gtsam/dubrovnik-1-1-pre.txt");
  Result<BalProblem> bal = ReadBal(path);
  ASSERT_TRUE(bal.ok()) << bal.status().message();
  Problem problem;
  AddBalToProblem(*bal, RobustKernel{LossType::kPseudoHuber, 1.0}, &problem);
  const std::vector<double> before = problem.parameters();

  BatchSettings settings;
  settings.num_threads = kThreads;
  settings.regularization = 0.0;
  settings.max_regularization = 0.0;
  for (int method = 0; method < 2; ++method) {
    Summary s;
    if (method == 0) {
      DogLegOptions options;
      options.settings = settings;
      s = SolveDogLeg(options, &problem);
    } else {
      GaussNewtonOptions options;
      options.settings = settings;
      s = SolveGaussNewton(options, &problem);
    }
    SCOPED_TRACE(s.BriefReport());
    EXPECT_EQ(s.termination, TerminationType::kFailure);
    EXPECT_FALSE(s.IsSolutionUsable());
    EXPECT_NE(s.message.find("rank deficient"), std::string::npos) << s.message;
    // On kFailure the estimate is exactly what it was before the call.
    EXPECT_TRUE(problem.parameters() == before);
  }
}

// dubrovnik-3-7 has 19 observations (38 residuals) for 48 unknowns: the
// optimum is an exact fit (cost ~1e-17 for dog-leg and GN, 0 for Ceres LM in
// 81-87 iterations). LM (HZ A6.2) is slow here: lambda ping-pongs between
// 1e-5 (accepted) and 1e-6 (rejected) and needs ~280 iterations, so it gets
// k_max = 500 (with the default 100 it stops usable, kNoConvergence, at 0.0198).
class SmallRealProblemTest : public ::testing::TestWithParam<int> {};

TEST_P(SmallRealProblemTest, ThreeCamerasSevenPointsConverge) {
  RISE_REQUIRE_DATASET(path, "bal/gtsam/dubrovnik-3-7-pre.txt");
  Result<BalProblem> bal = ReadBal(path);
  ASSERT_TRUE(bal.ok()) << bal.status().message();
  Problem problem;
  AddBalToProblem(*bal, RobustKernel{LossType::kPseudoHuber, 1.0}, &problem);
  BatchSettings settings;
  settings.num_threads = kThreads;
  Summary s;
  switch (GetParam()) {
    case 0: {
      DogLegOptions o;
      o.settings = settings;
      s = SolveDogLeg(o, &problem);
      break;
    }
    case 1: {
      GaussNewtonOptions o;
      o.settings = settings;
      s = SolveGaussNewton(o, &problem);
      break;
    }
    default: {
      LevenbergMarquardtOptions o;
      o.settings = settings;
      o.settings.stop.max_iterations = 500;
      s = SolveLevenbergMarquardt(o, &problem);
      break;
    }
  }
  SCOPED_TRACE(s.BriefReport());
  ASSERT_TRUE(s.IsSolutionUsable());
  EXPECT_EQ(s.termination, TerminationType::kConverged);
  EXPECT_TRUE(AllFinite(problem.parameters()));
  EXPECT_TRUE(std::isfinite(s.final_cost));
  EXPECT_LT(s.final_cost, s.initial_cost);
  EXPECT_NEAR(s.final_cost, problem.Cost(1), 1e-9 * s.final_cost);
}

std::string MethodName(const ::testing::TestParamInfo<int>& test_info) {
  static const char* const kNames[] = {"dogleg", "gn", "lm"};
  return kNames[test_info.param];
}

INSTANTIATE_TEST_SUITE_P(Methods, SmallRealProblemTest, ::testing::Values(0, 1, 2), MethodName);

TEST(DegeneracyTest, PointsBehindCamerasKeepBalResiduals) {
  RISE_REQUIRE_DATASET(path, "bal/ladybug/problem-49-7776-pre.txt.bz2");
  Result<BalProblem> bal = ReadBal(path);
  ASSERT_TRUE(bal.ok()) << bal.status().message();
  Problem problem;
  const BalProblemIds ids = AddBalToProblem(*bal, RobustKernel{LossType::kPseudoHuber, 1.0}, &problem);

  // BAL looks down -z: an observation is behind its camera when P.z > 0.
  std::vector<int> behind;
  for (int i = 0; i < bal->num_observations(); ++i) {
    if (CameraPoint(problem, ids, bal->observations[i]).z() > 0.0) behind.push_back(i);
  }
  // The count for the initial estimate of ladybug-49.
  EXPECT_EQ(behind.size(), 31u);

  DogLegOptions options;
  options.settings.num_threads = kThreads;
  const Summary s = SolveDogLeg(options, &problem);
  SCOPED_TRACE(s.BriefReport());
  ASSERT_TRUE(s.IsSolutionUsable());
  EXPECT_TRUE(std::isfinite(s.final_cost));
  EXPECT_LT(s.final_cost, s.initial_cost);
  EXPECT_TRUE(AllFinite(problem.parameters()));

  // Every factor's residual is BAL's projection minus the observation (the
  // factors were added in file order, so factor i is observation i): no
  // residual is zeroed, or replaced, for a point behind the camera.
  auto expect_bal_residual = [&](int i) {
    const BalObservation& o = bal->observations[i];
    const Factor& factor = problem.factor(i);
    const double* values[2] = {problem.values(ids.cameras[o.camera]), problem.values(ids.points[o.point])};
    double r[2];
    if (!factor.Evaluate(values, r, nullptr)) {
      ADD_FAILURE() << "observation " << i << " undefined";
      return;
    }
    double u[2];
    ASSERT_TRUE(ProjectBal(values[0], values[1], u, nullptr, nullptr));
    EXPECT_EQ(r[0], u[0] - o.x) << "observation " << i;
    EXPECT_EQ(r[1], u[1] - o.y) << "observation " << i;
    if (r[0] == 0.0 && r[1] == 0.0) {
      EXPECT_TRUE(u[0] == o.x && u[1] == o.y) << "observation " << i << " has a zeroed residual";
    }
  };
  for (int i = 0; i < bal->num_observations(); ++i) expect_bal_residual(i);
  int nonzero = 0;
  for (int i : behind) {
    const BalObservation& o = bal->observations[i];
    const double* values[2] = {problem.values(ids.cameras[o.camera]), problem.values(ids.points[o.point])};
    double r[2];
    ASSERT_TRUE(problem.factor(i).Evaluate(values, r, nullptr));
    nonzero += (r[0] != 0.0 || r[1] != 0.0);
  }
  EXPECT_EQ(nonzero, static_cast<int>(behind.size()));
}

}  // namespace
}  // namespace rise
