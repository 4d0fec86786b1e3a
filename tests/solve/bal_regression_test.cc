// SPDX-License-Identifier: BSD-3-Clause
// Accuracy regression on the staged BAL problems: rise's Dog-Leg and LM must
// reach Ceres LM's final cost within 0.1% (same loss, same threads), and must
// not drift from the values recorded in bal_expected.json.
#include <algorithm>
#include <cctype>
#include <fstream>
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "rise/io/bal.h"
#include "rise/solve/batch_solvers.h"
#include "rise/solve/ceres_reference.h"
#include "testing/datasets.h"

namespace rise {
namespace {

// The accuracy requirement: within 0.1% of Ceres LM's final cost.
constexpr double kVsCeresTolerance = 1e-3;
// Drift from our own recorded value. Runs are deterministic for a thread
// count, but Release (-O3) and sanitizer (-O2) builds round sums differently;
// that perturbs trajectories at ~1e-12 and can move the function-tolerance
// stop (relative decrease 1e-6 per step) by an iteration or two, i.e. a few
// 1e-6 of the cost. 1e-4 leaves margin while catching any real change.
constexpr double kRegressionTolerance = 1e-4;
constexpr int kThreads = 2;
// Absolute floor for problems whose optimum is an exact fit (dubrovnik-3-7 has
// 38 residuals for 48 unknowns: cost 0): 0.05 is an RMS error of 0.05 px.
constexpr double kAbsoluteFloor = 0.05;

nlohmann::json LoadExpected() {
  std::ifstream in(testing::SourceDir() / "tests" / "solve" / "bal_expected.json");
  return nlohmann::json::parse(in);
}

class BalRegressionTest : public ::testing::TestWithParam<std::string> {};

Problem LoadProblem(const std::filesystem::path& path, BalProblem* bal) {
  Result<BalProblem> read = ReadBal(path);
  EXPECT_TRUE(read.ok()) << read.status().message();
  *bal = std::move(read).value();
  Problem problem;
  AddBalToProblem(*bal, RobustKernel{LossType::kPseudoHuber, 1.0}, &problem);
  return problem;
}

void ExpectMatches(const Summary& summary, double expected_self, double ceres_lm) {
  ASSERT_TRUE(summary.IsSolutionUsable()) << summary.BriefReport();
  EXPECT_NEAR(summary.final_cost, ceres_lm, std::max(kVsCeresTolerance * ceres_lm, kAbsoluteFloor))
      << summary.method << " vs Ceres LM; " << summary.BriefReport();
  EXPECT_NEAR(summary.final_cost, expected_self, std::max(kRegressionTolerance * expected_self, kAbsoluteFloor))
      << summary.method << " drifted from its recorded value; " << summary.BriefReport();
}

TEST_P(BalRegressionTest, DogLegAndLmMatchCeresLm) {
  const std::string name = GetParam();
  RISE_REQUIRE_DATASET(path, name);
  const nlohmann::json expected = LoadExpected()["problems"][name];
  ASSERT_FALSE(expected.is_null()) << "no expected values for " << name;
  const double ceres_lm = expected["ceres-lm"]["final_cost"];

  BalProblem bal;
  {
    Problem problem = LoadProblem(path, &bal);
    DogLegOptions options;
    options.settings.num_threads = kThreads;
    ExpectMatches(SolveDogLeg(options, &problem), expected["dogleg"]["final_cost"], ceres_lm);
  }
  {
    Problem problem = LoadProblem(path, &bal);
    LevenbergMarquardtOptions options;
    options.settings.num_threads = kThreads;
    ExpectMatches(SolveLevenbergMarquardt(options, &problem), expected["lm"]["final_cost"], ceres_lm);
  }
}

INSTANTIATE_TEST_SUITE_P(Staged,
                         BalRegressionTest,
                         ::testing::Values("bal/gtsam/dubrovnik-3-7-pre.txt",
                                           "bal/ladybug/bal-ladybug-problem-49-7776-pre-shrink-1800.txt",
                                           "bal/ladybug/problem-49-7776-pre.txt.bz2",
                                           "bal/trafalgar/problem-21-11315-pre.txt.bz2",
                                           "bal/ladybug/problem-73-11032-pre.txt",
                                           "bal/dubrovnik/problem-16-22106-pre.txt.bz2"),
                         [](const ::testing::TestParamInfo<std::string>& param_info) {
                           std::string n = param_info.param.substr(param_info.param.find_last_of('/') + 1);
                           for (char& c : n) {
                             if (!isalnum(static_cast<unsigned char>(c))) c = '_';
                           }
                           return n;
                         });

// The reference itself is re-run on the small problems, so a Ceres upgrade or
// a broken wrapper shows up here rather than as a silent change of the target.
TEST(BalRegression, CeresReferenceReproducesRecordedCost) {
  const std::string name = "bal/ladybug/bal-ladybug-problem-49-7776-pre-shrink-1800.txt";
  RISE_REQUIRE_DATASET(path, name);
  const double recorded = LoadExpected()["problems"][name]["ceres-lm"]["final_cost"];
  BalProblem bal;
  Problem problem = LoadProblem(path, &bal);
  CeresReferenceOptions options;
  options.num_threads = kThreads;
  const Summary summary = SolveWithCeres(options, &problem);
  ASSERT_TRUE(summary.IsSolutionUsable()) << summary.BriefReport();
  EXPECT_NEAR(summary.final_cost, recorded, kRegressionTolerance * recorded) << summary.BriefReport();
}

}  // namespace
}  // namespace rise
