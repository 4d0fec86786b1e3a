// SPDX-License-Identifier: BSD-3-Clause
// Online BA (one camera per update, OnlineRunOptions' defaults) against batch dog-leg
// on small synthetic scenes: fast enough for the sanitizer pass.
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "rise/core/camera.h"
#include "rise/io/synthetic_bal.h"
#include "rise/model/problem.h"
#include "rise/online/feeds.h"
#include "rise/solve/batch_solvers.h"

namespace rise {
namespace {

bool Verbose() { return std::getenv("RISE_TEST_VERBOSE") != nullptr; }

void PrintStep(const FeedStep& s) {
  const UpdateSummary& u = s.update;
  std::printf(
      "%5d item %5d relin %d acc %d rho %9.3g radius %9.3g |h| %9.3g %-6s S %12.6g  t %.2e moved %d points %d\n",
      s.step,
      s.item,
      u.relinearized,
      u.accepted,
      u.rho,
      u.radius,
      u.step_norm,
      StepKindName(u.step_kind),
      u.objective,
      u.time_s,
      u.variables_moved,
      u.points_eliminated);
}

OnlineRunOptions BaOptions(IncrementalMethod method) {
  OnlineRunOptions o;  // online BA's defaults.
  o.incremental.method = method;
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

// Largest camera-centre error after the best similarity alignment (the gauge).
double AlignedCentreError(const BalProblem& estimate, const BalProblem& truth) {
  const int n = truth.num_cameras();
  Eigen::Matrix3Xd est(3, n), ref(3, n);
  for (int i = 0; i < n; ++i) {
    est.col(i) = BalCameraCenter(estimate.camera(i));
    ref.col(i) = BalCameraCenter(truth.camera(i));
  }
  const Eigen::Matrix4d T = Eigen::umeyama(est, ref, /*with_scaling=*/true);
  return ((T.topLeftCorner<3, 3>() * est).colwise() + T.topRightCorner<3, 1>() - ref).colwise().norm().maxCoeff();
}

BalProblem BatchDogLegEstimate(const BalProblem& bal, const RobustKernel& kernel) {
  Problem problem;
  const BalProblemIds ids = AddBalToProblem(bal, kernel, &problem);
  const Summary s = SolveDogLeg(DogLegOptions(), &problem);
  EXPECT_TRUE(s.IsSolutionUsable()) << s.BriefReport();
  BalProblem out = bal;
  CopyEstimateToBal(problem, ids, &out);
  return out;
}

// A fifth of the observations moved 10-60 px: pseudo-Huber (b = 1 px) keeps
// batch dog-leg's and RISE's camera centres within 2x of what the same scene
// gives without outliers, and the unrobust solve is far worse. This is the
// robustness the kernels exist for, as a regression test. Measured when
// written: 1.37x (batch dog-leg), 1.35x (RISE), 26x without a kernel.
TEST(OnlineBalTest, TwentyPercentGrossOutliersBarelyMoveTheRobustCameras) {
  SyntheticBalOptions so;
  so.num_cameras = 10;
  so.num_points = 300;
  so.pixel_noise = 0.5;
  so.seed = 11;
  so.outlier_fraction = 0.0;
  const SyntheticBal clean = MakeSyntheticBal(so);
  so.outlier_fraction = 0.2;
  const SyntheticBal dirty = MakeSyntheticBal(so);
  ASSERT_EQ(clean.truth.cameras, dirty.truth.cameras);  // same scene, same noise; only the outliers differ.
  const RobustKernel huber{LossType::kPseudoHuber, 1.0};
  const double reference = AlignedCentreError(BatchDogLegEstimate(clean.problem, huber), clean.truth);
  const double robust = AlignedCentreError(BatchDogLegEstimate(dirty.problem, huber), dirty.truth);
  const double unrobust = AlignedCentreError(BatchDogLegEstimate(dirty.problem, RobustKernel{}), dirty.truth);
  BalProblem online;
  const OnlineRun run = SolveBalOnline(dirty.problem, BaOptions(IncrementalMethod::kRise), &online);
  ASSERT_FALSE(run.failed) << run.summary.message;
  const double rise = AlignedCentreError(online, dirty.truth);
  if (Verbose()) {
    std::printf("centre error: clean %.4g, 20%% outliers: pseudo-Huber dog-leg %.4g (%.2fx), RISE %.4g (%.2fx), "
                "no kernel %.4g (%.1fx)\n",
                reference, robust, robust / reference, rise, rise / reference, unrobust, unrobust / reference);
  }
  EXPECT_LE(robust, 2.0 * reference);
  EXPECT_LE(rise, 2.0 * reference);
  EXPECT_GE(unrobust, 5.0 * reference);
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
  std::printf("corrupted start: cost %.2f without registration, %.2f with, batch %.2f\n",
              0.5 * plain.objective,
              0.5 * registered.objective,
              batch);
  EXPECT_GT(plain.objective, registered.objective);
}

// With no two cameras sharing a point nothing enters online; the final
// batch rounds still take every observation in, as a batch solve does.
TEST(OnlineBalTest, ObservationsThatNeverEnterOnlineJoinTheFinalRounds) {
  SyntheticBalOptions so;
  so.num_cameras = 2;
  so.num_points = 20;
  const SyntheticBal scene = MakeSyntheticBal(so);
  BalProblem one;
  one.cameras.assign(scene.problem.camera(0), scene.problem.camera(0) + 9);
  one.points.assign(scene.problem.point(0), scene.problem.point(0) + 3);
  BalObservation ob = scene.problem.observations[0];
  ob.camera = 0;
  ob.point = 0;
  ob.x += 3.0;  // off by 3 px: something to fit.
  one.observations.push_back(ob);
  const OnlineRun run = SolveBalOnline(one, BaOptions(IncrementalMethod::kRise), nullptr);
  ASSERT_FALSE(run.failed) << run.summary.message;
  EXPECT_EQ(run.factors, 1);
  EXPECT_FALSE(run.steps.empty());
  EXPECT_LT(run.objective, 1e-6);  // 12 unknowns, 2 residuals: an exact fit.
}

// A camera with no observations: every final batch round warned about it
// again, and rise bal printed the same warning once per round.
TEST(OnlineBalTest, FinalRoundsWarnOnceAboutAnUnobservedCamera) {
  SyntheticBalOptions so;
  so.num_cameras = 4;
  so.num_points = 30;
  BalProblem bal = MakeSyntheticBal(so).problem;
  bal.cameras.insert(bal.cameras.end(), bal.cameras.begin(), bal.cameras.begin() + 9);  // camera 4, never observed
  const OnlineRun run = SolveBalOnline(bal, BaOptions(IncrementalMethod::kRise), nullptr);
  ASSERT_FALSE(run.failed) << run.summary.message;
  ASSERT_FALSE(run.summary.warnings.empty());
  std::vector<std::string> sorted = run.summary.warnings;
  std::sort(sorted.begin(), sorted.end());
  EXPECT_EQ(std::adjacent_find(sorted.begin(), sorted.end()), sorted.end()) << "a warning repeats";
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
