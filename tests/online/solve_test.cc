// SPDX-License-Identifier: BSD-3-Clause
// Solve() for BAL problems and pose graphs: every method through one call,
// and bad options as a Status or a kFailure Summary naming the field.
#include "rise/online/solve.h"

#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "rise/io/sphere_generator.h"
#include "rise/io/synthetic_bal.h"

namespace rise {
namespace {

PoseGraph SmallSphere() {
  SphereOptions sphere;
  sphere.steps = 6;
  sphere.slices = 4;
  sphere.seed = 5;
  return GenerateSphereInstance(sphere).graph;
}

TEST(PoseGraphSolveTest, BatchAndIncrementalMethodsEndNearEachOther) {
  const PoseGraph graph = SmallSphere();
  PoseGraphSolveOptions o;
  Result<PoseGraphRun> batch = Solve(o, graph);
  ASSERT_TRUE(batch.ok()) << batch.status().message();
  ASSERT_FALSE(batch->failed) << batch->message;
  EXPECT_EQ(batch->method, Method::kDogLeg);
  EXPECT_EQ(static_cast<int>(batch->estimate.size()), graph.num_poses());
  o.solve.method = Method::kRise;
  Result<PoseGraphRun> rise = Solve(o, graph);
  ASSERT_TRUE(rise.ok()) << rise.status().message();
  ASSERT_FALSE(rise->failed) << rise->message;
  EXPECT_EQ(rise->iterations, graph.num_poses());
  EXPECT_EQ(rise->initial_objective, batch->initial_objective);
  EXPECT_NEAR(rise->objective, batch->objective, 0.05 * batch->objective + 1e-9);
}

TEST(PoseGraphSolveTest, BadOptionsAreAStatusNamingTheField) {
  const PoseGraph graph = SmallSphere();
  PoseGraphSolveOptions o;
  o.solve.method = Method::kCeresLevenbergMarquardt;
  Result<PoseGraphRun> run = Solve(o, graph);
  ASSERT_FALSE(run.ok());
  EXPECT_NE(run.status().message().find("ceres-lm"), std::string::npos) << run.status().message();
  o.solve.method = Method::kIsam;
  o.incremental.reorder_work_ratio = -1.0;
  run = Solve(o, graph);
  ASSERT_FALSE(run.ok());
  EXPECT_NE(run.status().message().find("reorder_work_ratio"), std::string::npos) << run.status().message();
  o = PoseGraphSolveOptions();
  o.solve.max_iterations = 0;
  o.solve.num_threads = 0;
  run = Solve(o, graph);
  ASSERT_FALSE(run.ok());
  EXPECT_NE(run.status().message().find("num_threads"), std::string::npos) << run.status().message();
}

TEST(BalSolveTest, InvalidOptionsAreAFailedSummaryAndLeaveTheProblem) {
  SyntheticBalOptions scene;
  scene.num_cameras = 4;
  scene.num_points = 60;
  BalProblem bal = MakeSyntheticBal(scene).problem;
  const BalProblem before = bal;
  BalSolveOptions o;
  o.constant_cameras = {4};
  Summary s = Solve(o, &bal);
  EXPECT_EQ(s.termination, TerminationType::kFailure);
  EXPECT_NE(s.message.find("constant_cameras"), std::string::npos) << s.message;
  o.constant_cameras = {0};
  o.solve.method = Method::kRise;
  o.online.final_round_iterations = 0;
  s = Solve(o, &bal);
  EXPECT_EQ(s.termination, TerminationType::kFailure);
  EXPECT_NE(s.message.find("final_round_iterations"), std::string::npos) << s.message;
  EXPECT_EQ(bal.cameras, before.cameras);
  EXPECT_EQ(bal.points, before.points);
}

}  // namespace
}  // namespace rise
