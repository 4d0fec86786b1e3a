// SPDX-License-Identifier: BSD-3-Clause
// Method names, and Solve(SolveOptions, Problem*) against each method's own
// solver: the same options give the same run; bad input is a kFailure
// Summary that leaves the problem as it was.
#include "rise/solve/method.h"

#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "rise/io/bal.h"
#include "rise/io/synthetic_bal.h"
#include "rise/model/problem.h"
#include "rise/solve/batch_solvers.h"

namespace rise {
namespace {

Problem SmallProblem() {
  SyntheticBalOptions o;
  o.num_cameras = 4;
  o.num_points = 60;
  Problem problem;
  AddBalToProblem(MakeSyntheticBal(o).problem, RobustKernel{LossType::kPseudoHuber, 1.0}, &problem);
  return problem;
}

TEST(MethodTest, NamesRoundTripAndUnknownNamesListTheValidOnes) {
  EXPECT_EQ(AllMethods().size(), 7u);
  for (Method m : AllMethods()) {
    Result<Method> parsed = ParseMethod(MethodName(m));
    ASSERT_TRUE(parsed.ok()) << MethodName(m);
    EXPECT_EQ(*parsed, m);
    EXPECT_EQ(IsIncremental(m), m == Method::kRise || m == Method::kIsam) << MethodName(m);
  }
  const Result<Method> unknown = ParseMethod("newton");
  ASSERT_FALSE(unknown.ok());
  for (Method m : AllMethods()) {
    EXPECT_NE(unknown.status().message().find(MethodName(m)), std::string::npos) << unknown.status().message();
  }
  EXPECT_EQ(IncrementalMethodOf(Method::kIsam), IncrementalMethod::kIsam);
}

TEST(MethodTest, SolveRunsTheMethodWithItsPreset) {
  SolveOptions options;
  options.method = Method::kLevenbergMarquardt;
  options.paper_preset = true;
  options.max_iterations = 5;
  Problem via_solve = SmallProblem();
  const Summary a = Solve(options, &via_solve);
  LevenbergMarquardtOptions direct = LevenbergMarquardtOptions::PaperPreset();
  direct.settings.stop.max_iterations = 5;
  Problem via_lm = SmallProblem();
  const Summary b = SolveLevenbergMarquardt(direct, &via_lm);
  ASSERT_TRUE(a.IsSolutionUsable()) << a.message;
  EXPECT_EQ(a.method, "lm");
  EXPECT_EQ(a.iterations, b.iterations);
  EXPECT_EQ(a.final_cost, b.final_cost);
  EXPECT_EQ(via_solve.parameters(), via_lm.parameters());
}

TEST(MethodTest, IncrementalMethodsAndInvalidOptionsFailAndLeaveTheProblem) {
  Problem problem = SmallProblem();
  const std::vector<double> before = problem.parameters();
  SolveOptions options;
  options.method = Method::kRise;
  Summary s = Solve(options, &problem);
  EXPECT_EQ(s.termination, TerminationType::kFailure);
  EXPECT_NE(s.message.find("incremental"), std::string::npos) << s.message;
  options.method = Method::kDogLeg;
  options.num_threads = 0;
  EXPECT_NE(options.Validate().message().find("num_threads"), std::string::npos) << options.Validate().message();
  s = Solve(options, &problem);
  EXPECT_EQ(s.termination, TerminationType::kFailure);
  EXPECT_NE(s.message.find("num_threads"), std::string::npos) << s.message;
  EXPECT_EQ(problem.parameters(), before);
}

}  // namespace
}  // namespace rise
