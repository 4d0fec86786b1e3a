// SPDX-License-Identifier: BSD-3-Clause
// Online pose-graph runs (one pose per update) against batch optima.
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

}  // namespace
}  // namespace rise
