// SPDX-License-Identifier: BSD-3-Clause
// Online pose-graph runs (one pose per update) and a real BAL feed (one
// camera per update) against batch optima.
#include "rise/online/feeds.h"

#include <algorithm>
#include <cmath>
#include <array>
#include <cstdio>
#include <cstdlib>
#include <vector>

#include <gtest/gtest.h>

#include "rise/core/se3.h"
#include "rise/io/bal.h"
#include "rise/io/pose_graph.h"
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
// Invalid options are a failed run naming the field, never an abort (they
// reached RISE_CHECKs in the final rounds before).
TEST(OnlinePoseGraphTest, InvalidOptionsAreAFailedRunNamingTheField) {
  PoseGraph graph;
  graph.poses = {{0, 0, 0, 0, 0, 0}, {0, 0, 0, 1, 0, 0}};
  PoseGraph::Edge e;
  e.j = 1;
  e.measurement = {0, 0, 0, 1, 0, 0};
  graph.edges.push_back(e);
  OnlineRunOptions o = OnlineRunOptions::PoseGraph();
  EXPECT_TRUE(o.Validate().ok());
  o.final_regularization = 1.0;
  o.final_relinearizations = 3;
  const OnlineRun run = SolvePoseGraphOnline(graph, o);
  EXPECT_TRUE(run.failed);
  EXPECT_EQ(run.summary.termination, TerminationType::kFailure);
  EXPECT_NE(run.summary.message.find("final_regularization"), std::string::npos) << run.summary.message;
  o = OnlineRunOptions::PoseGraph();
  o.final_round_iterations = 0;
  EXPECT_NE(o.Validate().message().find("final_round_iterations"), std::string::npos);
  o = OnlineRunOptions::PoseGraph();
  o.incremental.regularization = 2.0;
  EXPECT_FALSE(o.Validate().ok());
}

TEST(OnlinePoseGraphTest, EulerParametrizationMatchesSe3OnASmallSphere) {
  SphereOptions sphere;
  sphere.steps = 10;
  sphere.slices = 10;
  sphere.seed = 3;
  const SphereInstance instance = GenerateSphereInstance(sphere);
  OnlineRunOptions o = OnlineRunOptions::PoseGraph();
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
    OnlineRunOptions o = OnlineRunOptions::PoseGraph();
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

// The first `n` poses of a graph and the edges among them.
PoseGraph Prefix(const PoseGraph& graph, int n) {
  PoseGraph p;
  p.has_initial_poses = graph.has_initial_poses;
  p.poses.assign(graph.poses.begin(), graph.poses.begin() + std::min(n, graph.num_poses()));
  for (const PoseGraph::Edge& e : graph.edges) {
    if (e.i < p.num_poses() && e.j < p.num_poses()) p.edges.push_back(e);
  }
  return p;
}

// Every staged pose graph, one pose per update, against batch dog-leg from
// the file's poses. The first 1000 poses keep the Release suite short (the
// whole runs are in docs/benchmarks.md); torus3D's trust region used to
// collapse within the first 100 (exact fit: rounding-level steps, rho noise)
// and never let RISE move again (+16000%). cubicle.g2o is not here: its
// information matrices are indefinite, and the reader refuses it.
TEST(OnlinePoseGraphTest, EveryStagedGraphOnlineEndsNoWorseThanBatchDogLeg) {
  const int kPoses = 1000;
  for (const char* name : {"posegraph/parking-garage.g2o", "posegraph/sphere_bignoise_vertex3.g2o",
                           "posegraph/sphere_smallnoise.graph", "posegraph/torus3D.g2o"}) {
    SCOPED_TRACE(name);
    RISE_REQUIRE_DATASET(path, name);
    Result<PoseGraph> full = ReadPoseGraph(path);
    ASSERT_TRUE(full.ok()) << full.status().message();
    const PoseGraph graph = Prefix(*full, kPoses);

    Problem batch;
    const PoseGraphIds ids = AddPoseGraphToProblem(graph, RobustKernel(), &batch);
    batch.SetConstant(ids.poses[0], true);
    DogLegOptions d;
    d.settings.num_threads = 2;
    d.settings.linear_solver.dense_threshold = 0;
    const Summary bs = SolveDogLeg(d, &batch);
    ASSERT_TRUE(bs.IsSolutionUsable()) << bs.BriefReport();
    const double batch_objective = batch.Objective();

    OnlineRunOptions o = OnlineRunOptions::PoseGraph();
    o.incremental.method = IncrementalMethod::kRise;
    o.incremental.relinearize_every = 100;
    o.incremental.num_threads = 2;
    o.final_relinearizations = 10;
    o.final_tolerance = 1e-9;
    const OnlineRun run = SolvePoseGraphOnline(graph, o);
    ASSERT_FALSE(run.failed) << run.summary.message;
    double online = 0.0;
    int moved = 0;
    for (const FeedStep& st : run.steps) {
      if (st.item < 0) continue;
      online = st.update.objective;
      moved += st.update.accepted && st.update.step_norm > 0.0 && !st.update.degenerate_step ? 1 : 0;
    }
    std::printf("%s, %d poses: batch dog-leg S %.6g (%s); RISE online %.6g (%+.3f%%, %d updates moved the estimate), "
                "after final relinearizations %.6g (%+.2e)\n",
                name, graph.num_poses(), batch_objective, TerminationTypeName(bs.termination), online,
                100.0 * (online / batch_objective - 1.0), moved, run.objective, run.objective / batch_objective - 1.0);
    // Between relinearizations the estimate is a step from a linearization
    // point up to 100 poses old (the paper's Table II: RISE +11% online).
    EXPECT_LT(online, 1.05 * batch_objective);
    // From there, relinearizations end where batch dog-leg ends, or lower:
    // the feed's predicted poses can reach a better minimum than the file's.
    EXPECT_LT(run.objective, (1.0 + 1e-4) * batch_objective);
  }
}

// The ladybug feed camera by camera with local steps (the defaults) and with
// every step global: both end within 1% of batch dog-leg (recorded in
// tests/solve/bal_expected.json: 2032.618), and the local run takes a good
// part of its camera updates as local steps (20 of 48 when written: the
// first cameras, every fifth update and the full relinearizations are
// global, and so is a local set with more than half of these 1800 points).
TEST(OnlineBalFeedTest, LocalStepsEndAtTheBatchOptimumOfLadybug) {
  RISE_REQUIRE_DATASET(path, "bal/ladybug/bal-ladybug-problem-49-7776-pre-shrink-1800.txt");
  Result<BalProblem> bal = ReadBal(path);
  ASSERT_TRUE(bal.ok()) << bal.status().message();
  constexpr double kBatchCost = 2032.6183250733561;
  for (int local_cameras : {6, 0}) {
    SCOPED_TRACE("local_cameras " + std::to_string(local_cameras));
    OnlineRunOptions o;  // online BA's defaults.
    o.incremental.local_cameras = local_cameras;
    o.incremental.num_threads = 2;
    const OnlineRun run = SolveBalOnline(*bal, o, nullptr);
    ASSERT_FALSE(run.failed) << run.summary.message;
    EXPECT_EQ(run.summary.termination, TerminationType::kConverged) << run.summary.message;
    EXPECT_NEAR(0.5 * run.objective, kBatchCost, 0.01 * kBatchCost);
    int updates = 0, local = 0, widest = 0;
    for (const FeedStep& st : run.steps) {
      if (st.item < 0) continue;
      ++updates;
      if (!st.update.local_step) continue;
      ++local;
      widest = std::max(widest, st.update.local_variables);
    }
    if (local_cameras == 0) {
      EXPECT_EQ(local, 0);
    } else {
      EXPECT_GT(local, updates / 3) << "of " << updates << " camera updates";
      // At most half the points (and 7 of 49 cameras) are ever freed at once.
      EXPECT_LE(widest, bal->num_points() / 2 + 7);
    }
  }
}

}  // namespace
}  // namespace rise
