// SPDX-License-Identifier: BSD-3-Clause
// Online runs (one pose / one camera per update) against batch optima.
#include "rise/online/feeds.h"

#include <algorithm>
#include <array>
#include <cstdio>
#include <cstdlib>
#include <vector>

#include <gtest/gtest.h>

#include "rise/core/se3.h"
#include "rise/io/sphere_generator.h"
#include "rise/model/problem.h"
#include "rise/io/synthetic_bal.h"
#include "rise/solve/batch_solvers.h"
#include "testing/datasets.h"

namespace rise {
namespace {

bool Verbose() { return std::getenv("RISE_TEST_VERBOSE") != nullptr; }

void PrintStep(const FeedStep& s) {
  const UpdateSummary& u = s.update;
  std::printf("%5d item %5d relin %d acc %d rho %9.3g radius %9.3g |h| %9.3g %-6s S %12.6g  t %.2e (lin %.1e fac %.1e sol %.1e eval %.1e) rows %d nnz %lld\n",
              s.step, s.item, u.relinearized, u.accepted, u.rho, u.radius, u.step_norm, StepKindName(u.step_kind),
              u.objective, u.time_s, u.linearize_time_s, u.factor_time_s, u.solve_time_s, u.evaluate_time_s,
              u.rows_touched, u.r_nonzeros);
}

// iSAM 1.6's Euler parametrization on a 10 x 10 sphere: RISE ends near where it
// ends on SE(3) (the same objective, to first order the same whitening), and
// poses_out comes back as (w, t) (the two estimates need not coincide: the
// two models have different local minima of about the same S).
TEST(OnlinePoseGraphTest, EulerParametrizationMatchesSe3OnASmallSphere) {
  SphereOptions sphere;
  sphere.steps = 10;
  sphere.slices = 10;
  sphere.seed = 3;
  const SphereInstance instance = GenerateSphereInstance(sphere);
  OnlineRunOptions o;
  o.incremental.method = IncrementalMethod::kRise;
  o.incremental.relinearize_every = 10;
  o.final_relinearizations = 5;
  std::vector<std::array<double, 6>> se3_poses, euler_poses;
  const OnlineRun se3 = SolvePoseGraphOnline(instance.graph, o, &se3_poses);
  o.pose_parametrization = PoseParametrization::kEuler;
  const OnlineRun euler = SolvePoseGraphOnline(instance.graph, o, &euler_poses);
  ASSERT_FALSE(se3.failed) << se3.summary.message;
  ASSERT_FALSE(euler.failed) << euler.summary.message;
  EXPECT_EQ(euler.steps.size(), se3.steps.size());
  EXPECT_NEAR(euler.objective, se3.objective, 0.05 * se3.objective);
  // poses_out is (w, t): the SE(3) objective there is the Euler run's own, up
  // to the second-order difference of the two residual definitions.
  PoseGraph at_euler = instance.graph;
  at_euler.poses = euler_poses;
  Problem problem;
  AddPoseGraphToProblem(at_euler, o.kernel, &problem);
  EXPECT_NEAR(problem.Objective(), euler.objective, 0.05 * euler.objective);
  std::printf("10 x 10 sphere, RISE: S = %.2f (se3), %.2f (euler), SE(3) S at the euler estimate %.2f\n",
              se3.objective, euler.objective, problem.Objective());
}

TEST(OnlinePoseGraphTest, Sphere2500EndsAtTheBatchOptimum) {
  RISE_REQUIRE_DATASET(path, "posegraph/sphere2500.txt");
  Result<PoseGraph> graph = ReadPoseGraph(path);
  ASSERT_TRUE(graph.ok()) << graph.status().message();
  // iSAM ends at the same point here (no robust kernel); `rise bench posegraph` times both.
  for (IncrementalMethod method : {IncrementalMethod::kRise}) {
    OnlineRunOptions o;
    o.incremental.method = method;
    o.incremental.relinearize_every = 100;
    o.incremental.num_threads = 2;
    if (Verbose()) o.progress = [](const FeedStep& s) { if (s.update.relinearized || s.step % 100 == 99) PrintStep(s); };
    const OnlineRun run = SolvePoseGraphOnline(*graph, o);
    SCOPED_TRACE(IncrementalMethodName(method));
    ASSERT_FALSE(run.failed) << run.summary.message;
    EXPECT_EQ(static_cast<int>(run.steps.size()), graph->num_poses());
    // 0.5 chi^2 at the batch optimum under the square-root reading (issue 3).
    const double optimum_cost = 7404.08;
    std::printf("%s: final cost %.4f, total %.2f s (linearize %.2f, factor+solve %.2f, evaluate %.2f)\n",
                IncrementalMethodName(method), 0.5 * run.objective, run.summary.total_time_s,
                run.summary.linearize_time_s, run.summary.linear_solve_time_s, run.summary.evaluate_time_s);
    double givens = 0, relin_lin = 0, relin_factor = 0, solve = 0, eval = 0;
    int relins = 0;
    for (const FeedStep& st : run.steps) {
      const UpdateSummary& u = st.update;
      if (u.relinearized) relin_lin += u.linearize_time_s, relin_factor += u.factor_time_s, ++relins;
      else givens += u.factor_time_s;
      solve += u.solve_time_s;
      eval += u.evaluate_time_s;
    }
    std::printf("  givens %.2f s, %d relinearizations %.2f s linearize + %.2f s factor, solve %.2f s, evaluate %.2f s\n",
                givens, relins, relin_lin, relin_factor, solve, eval);
    EXPECT_NEAR(0.5 * run.objective, optimum_cost, 1e-4 * optimum_cost);
  }
}

OnlineRunOptions BaOptions(IncrementalMethod method) {
  OnlineRunOptions o = BalOnlineDefaults(method);
  o.final_relinearizations = 20;
  if (Verbose()) o.progress = PrintStep;
  return o;
}

double BatchDogLegCost(const BalProblem& bal, const RobustKernel& kernel) {
  Problem problem;
  AddBalToProblem(bal, kernel, &problem);
  const Summary s = SolveDogLeg(DogLegOptions(), &problem);
  EXPECT_TRUE(s.IsSolutionUsable()) << s.BriefReport();
  return s.final_cost;
}

TEST(OnlineBalTest, CameraByCameraEndsWithinOnePercentOfBatch) {
  SyntheticBalOptions so;
  so.num_cameras = 10;
  so.num_points = 300;
  so.seed = 5;
  const SyntheticBal scene = MakeSyntheticBal(so);
  const double batch = BatchDogLegCost(scene.problem, BaOptions(IncrementalMethod::kRise).kernel);
  BalProblem estimate;
  const OnlineRun run = SolveBalOnline(scene.problem, BaOptions(IncrementalMethod::kRise), &estimate);
  ASSERT_FALSE(run.failed) << run.summary.message;
  int cameras = 0;
  for (const FeedStep& s : run.steps) cameras += s.item >= 0 ? 1 : 0;
  EXPECT_EQ(cameras, so.num_cameras - 1);  // the first pair arrives in one update.
  EXPECT_EQ(run.steps.front().update.update, 1);
  EXPECT_NEAR(0.5 * run.objective, batch, 0.01 * batch);
  EXPECT_EQ(run.summary.termination, TerminationType::kConverged) << run.summary.message;
  // The estimate written back is the solver's.
  Problem check;
  AddBalToProblem(estimate, BaOptions(IncrementalMethod::kRise).kernel, &check);
  EXPECT_NEAR(check.Cost(), 0.5 * run.objective, 1e-9 * batch);
}

// Points that start (or are flung) far behind their cameras sit where the
// robust cost is flat: no step brings them back, but re-triangulation does.
TEST(OnlineBalTest, RetriangulationBringsBackPointsFarBehindTheirCameras) {
  SyntheticBalOptions so;
  so.num_cameras = 8;
  so.num_points = 200;
  so.seed = 3;
  const SyntheticBal scene = MakeSyntheticBal(so);
  const double batch = BatchDogLegCost(scene.problem, BaOptions(IncrementalMethod::kRise).kernel);
  BalProblem corrupted = scene.problem;
  for (int p = 0; p < 20; ++p) {
    for (int k = 0; k < 3; ++k) corrupted.point(p)[k] *= -1e5;
  }
  OnlineRunOptions o = BaOptions(IncrementalMethod::kRise);
  // New points keep their (corrupted) file values: the pass alone must bring
  // them back. With IRLS a point that far out has weight ~ b / |r|, so every
  // step flings the ones just entered and is rejected (RegistrationKeeps...
  // below is the default feed on the same input); the sqrt(C) model keeps a
  // gradient there.
  o.register_cameras = false;
  o.incremental.robustification = Robustification::kSqrtCost;
  o.retriangulate = false;
  const OnlineRun without = SolveBalOnline(corrupted, o, nullptr);
  ASSERT_FALSE(without.failed) << without.summary.message;
  EXPECT_GT(0.5 * without.objective, 1.05 * batch);  // the problem this solves.
  o.retriangulate = true;
  const OnlineRun with = SolveBalOnline(corrupted, o, nullptr);
  ASSERT_FALSE(with.failed) << with.summary.message;
  EXPECT_NEAR(0.5 * with.objective, batch, 0.01 * batch);
  int moved = 0;
  for (const FeedStep& s : with.steps) moved += s.retriangulated;
  EXPECT_GE(moved, 20);
}

// The default feed registers each camera against the estimate and
// triangulates its new points there: initial values far off (here in the
// file's frame, a similarity away from it, and points flung behind the
// cameras) never enter as they are.
TEST(OnlineBalTest, RegistrationKeepsFileValuesOutOfTheOnlineEstimate) {
  SyntheticBalOptions so;
  so.num_cameras = 8;
  so.num_points = 200;
  so.seed = 3;
  const SyntheticBal scene = MakeSyntheticBal(so);
  const double batch = BatchDogLegCost(scene.problem, BaOptions(IncrementalMethod::kRise).kernel);
  BalProblem corrupted = scene.problem;
  for (int p = 0; p < 20; ++p) {
    for (int k = 0; k < 3; ++k) corrupted.point(p)[k] *= -1e5;
  }
  // Every camera shifted by 0.5 along its z axis (the scene is 2 units wide):
  // relative to the first pair's frame the rest start far off.
  for (int c = 0; c < corrupted.num_cameras(); ++c) corrupted.camera(c)[5] += 0.5;
  OnlineRunOptions o = BaOptions(IncrementalMethod::kRise);
  o.register_cameras = false;
  const OnlineRun plain = SolveBalOnline(corrupted, o, nullptr);
  o.register_cameras = true;
  const OnlineRun registered = SolveBalOnline(corrupted, o, nullptr);
  ASSERT_FALSE(registered.failed) << registered.summary.message;
  EXPECT_NEAR(0.5 * registered.objective, batch, 0.01 * batch);
  std::printf("corrupted start: cost %.2f without registration, %.2f with, batch %.2f\n", 0.5 * plain.objective,
              0.5 * registered.objective, batch);
  EXPECT_GT(plain.objective, registered.objective);
}

TEST(OnlineBalTest, ConstantCamerasStayPut) {
  SyntheticBalOptions so;
  so.num_cameras = 6;
  so.num_points = 120;
  const SyntheticBal scene = MakeSyntheticBal(so);
  OnlineRunOptions o = BaOptions(IncrementalMethod::kRise);
  o.constant_cameras = {0, 3};
  BalProblem estimate;
  const OnlineRun run = SolveBalOnline(scene.problem, o, &estimate);
  ASSERT_FALSE(run.failed) << run.summary.message;
  for (int c : {0, 3}) {
    for (int k = 0; k < 9; ++k) EXPECT_EQ(estimate.camera(c)[k], scene.problem.camera(c)[k]);
  }
  EXPECT_NE(estimate.camera(1)[0], scene.problem.camera(1)[0]);
}

}  // namespace
}  // namespace rise
