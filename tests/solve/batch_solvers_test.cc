// SPDX-License-Identifier: BSD-3-Clause
// End to end on a synthetic BA scene with known ground truth (STYLE.md 5:
// one scene, parameterized over every solver): dog-leg, Gauss-Newton, LM and
// Ceres's LM and dog-leg each converge to Ceres LM's cost, to the noise level
// in reprojection RMS, and to the true camera centres after a similarity
// alignment. Then the contract of the Solve functions: Summary fields, the
// paper preset, invalid options (kFailure, problem untouched), determinism,
// the iteration callback, mostly-constant problems, the default Summary.
#include "rise/solve/batch_solvers.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <map>
#include <ostream>
#include <memory>
#include <string>
#include <tuple>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "rise/core/camera.h"
#include "rise/io/bal.h"
#include "rise/io/synthetic_bal.h"
#include "rise/model/bal_reprojection_factor.h"
#include "rise/model/problem.h"
#include "rise/solve/ceres_reference.h"
#include "rise/solve/summary.h"

namespace rise {
namespace {

constexpr int kThreads = 2;

enum class Method { kDogLeg, kGaussNewton, kLevenbergMarquardt, kCeresLm, kCeresDogLeg };
const Method kAllMethods[] = {Method::kDogLeg, Method::kGaussNewton, Method::kLevenbergMarquardt, Method::kCeresLm,
                              Method::kCeresDogLeg};

const char* MethodName(Method m) {
  switch (m) {
    case Method::kDogLeg: return "dogleg";
    case Method::kGaussNewton: return "gn";
    case Method::kLevenbergMarquardt: return "lm";
    case Method::kCeresLm: return "ceres-lm";
    case Method::kCeresDogLeg: return "ceres-dogleg";
  }
  return "?";
}
bool IsRise(Method m) { return m != Method::kCeresLm && m != Method::kCeresDogLeg; }

Summary Solve(Method method, Problem* problem, int threads = kThreads, const IterationCallback& callback = {}) {
  BatchSettings settings;
  settings.num_threads = threads;
  settings.callback = callback;
  switch (method) {
    case Method::kDogLeg: {
      DogLegOptions o;
      o.settings = settings;
      return SolveDogLeg(o, problem);
    }
    case Method::kGaussNewton: {
      GaussNewtonOptions o;
      o.settings = settings;
      return SolveGaussNewton(o, problem);
    }
    case Method::kLevenbergMarquardt: {
      LevenbergMarquardtOptions o;
      o.settings = settings;
      return SolveLevenbergMarquardt(o, problem);
    }
    case Method::kCeresLm:
    case Method::kCeresDogLeg: {
      CeresReferenceOptions o;
      o.method = method == Method::kCeresLm ? CeresReferenceOptions::Method::kLevenbergMarquardt
                                            : CeresReferenceOptions::Method::kDogLeg;
      o.num_threads = threads;
      o.callback = callback;
      return SolveWithCeres(o, problem);
    }
  }
  return Summary();
}

struct SceneCase {
  const char* name;
  double outlier_fraction;
  LossType loss;
};
const SceneCase kClean{"clean", 0.0, LossType::kNone};
const SceneCase kOutliers{"outliers", 0.02, LossType::kPseudoHuber};

void PrintTo(const SceneCase& c, std::ostream* os) { *os << c.name; }
void PrintTo(Method m, std::ostream* os) { *os << MethodName(m); }

SyntheticBal MakeData(const SceneCase& c, int num_cameras = 8, int num_points = 200) {
  SyntheticBalOptions options;
  options.num_cameras = num_cameras;
  options.num_points = num_points;
  options.pixel_noise = 0.5;
  options.outlier_fraction = c.outlier_fraction;
  options.seed = 7;
  return MakeSyntheticBal(options);
}

struct Scene {
  SyntheticBal data;
  Problem problem;
  BalProblemIds ids;
};

// Heap-allocated: Problem is movable, but this keeps ids and data together.
std::unique_ptr<Scene> MakeScene(const SceneCase& c, int num_cameras = 8, int num_points = 200) {
  auto scene = std::make_unique<Scene>();
  scene->data = MakeData(c, num_cameras, num_points);
  scene->ids = AddBalToProblem(scene->data.problem, RobustKernel{c.loss, 1.0}, &scene->problem);
  return scene;
}

// Ceres LM's final cost on the scene (the accuracy reference), once per case.
double CeresLmCost(const SceneCase& c) {
  static std::map<std::string, double> cache;
  auto it = cache.find(c.name);
  if (it != cache.end()) return it->second;
  auto scene = MakeScene(c);
  const Summary s = Solve(Method::kCeresLm, &scene->problem);
  EXPECT_EQ(s.termination, TerminationType::kConverged) << s.BriefReport();
  return cache[c.name] = s.final_cost;
}

// Raw (unrobustified) reprojection RMS per coordinate over the observations
// whose measurement is not an injected outlier (|noisy - true| < 5 px, noise
// sigma 0.5 px, outliers move 10-60 px).
double InlierRms(const Scene& scene) {
  const auto& noisy = scene.data.problem.observations;
  const auto& truth = scene.data.truth.observations;
  double sum = 0.0;
  int count = 0;
  for (int f = 0; f < scene.problem.num_factors(); ++f) {
    if (std::hypot(noisy[f].x - truth[f].x, noisy[f].y - truth[f].y) > 5.0) continue;
    const Factor& factor = scene.problem.factor(f);
    const double* values[2] = {scene.problem.values(factor.variables()[0]), scene.problem.values(factor.variables()[1])};
    double r[2];
    EXPECT_TRUE(factor.Evaluate(values, r, nullptr));
    sum += r[0] * r[0] + r[1] * r[1];
    count += 2;
  }
  return std::sqrt(sum / count);
}

// Largest distance between the estimated camera centres, mapped by the best
// similarity (Umeyama), and the true ones.
double AlignedCentreError(const Scene& scene) {
  const int n = static_cast<int>(scene.ids.cameras.size());
  Eigen::Matrix3Xd est(3, n), truth(3, n);
  for (int i = 0; i < n; ++i) {
    est.col(i) = BalCameraCenter(scene.problem.values(scene.ids.cameras[i]));
    truth.col(i) = BalCameraCenter(scene.data.truth.camera(i));
  }
  const Eigen::Matrix4d T = Eigen::umeyama(est, truth, /*with_scaling=*/true);
  const Eigen::Matrix3Xd aligned = (T.topLeftCorner<3, 3>() * est).colwise() + T.topRightCorner<3, 1>();
  return (aligned - truth).colwise().norm().maxCoeff();
}

// Diameter of the true scene (cameras on a ring of radius 4-6).
double SceneSize(const Scene& scene) {
  double r = 0.0;
  for (int i = 0; i < scene.data.truth.num_cameras(); ++i) {
    r = std::max(r, BalCameraCenter(scene.data.truth.camera(i)).norm());
  }
  return 2.0 * r;
}

void ExpectSummaryFilled(const Summary& s, Method method, const Problem& problem) {
  EXPECT_EQ(s.method, MethodName(method));
  EXPECT_FALSE(s.message.empty());
  EXPECT_NE(s.message, "Solve() was not called");
  EXPECT_FALSE(s.records.empty());
  EXPECT_GE(s.iterations, 1);
  if (IsRise(method)) {
    EXPECT_EQ(s.iterations, static_cast<int>(s.records.size()));
  }
  // accepted_steps counts the accepted iterations, i.e. the accepted records
  // (for Ceres, not num_successful_steps, which counts its iteration 0).
  const auto accepted = std::count_if(s.records.begin(), s.records.end(),
                                      [](const IterationRecord& r) { return r.accepted; });
  EXPECT_GE(s.accepted_steps, 1);
  EXPECT_EQ(s.accepted_steps, accepted) << "records: " << s.records.size();
  EXPECT_LE(s.accepted_steps, s.iterations);
  EXPECT_GE(s.linear_solves, 1);
  EXPECT_EQ(s.num_threads, kThreads);
  EXPECT_GT(s.initial_cost, 0.0);
  EXPECT_GE(s.initial_cost, s.final_cost);
  EXPECT_GE(s.total_time_s, 0.0);
  EXPECT_GE(s.linearize_time_s, 0.0);
  EXPECT_GE(s.linear_solve_time_s, 0.0);
  EXPECT_GE(s.evaluate_time_s, 0.0);
  // The reported final cost is the problem's cost at the returned estimate.
  EXPECT_NEAR(s.final_cost, problem.Cost(1), 1e-9 * s.final_cost);
  double last_cumulative = 0.0;
  for (size_t i = 0; i < s.records.size(); ++i) {
    const IterationRecord& r = s.records[i];
    if (IsRise(method)) {
      EXPECT_EQ(r.iteration, static_cast<int>(i) + 1);
    }
    EXPECT_TRUE(std::isfinite(r.cost));
    EXPECT_GE(r.iteration_time_s, 0.0);
    EXPECT_GE(r.cumulative_time_s, last_cumulative);
    last_cumulative = r.cumulative_time_s;
    if (!r.accepted) {
      EXPECT_EQ(r.cost_change, 0.0);
    }
    if (IsRise(method) && method != Method::kGaussNewton && r.accepted) {
      EXPECT_GT(r.cost_change, 0.0);
    }
  }
  if (IsRise(method)) {
    EXPECT_EQ(s.records.back().cost, s.final_cost);
  }
}

class BatchSolverSceneTest : public ::testing::TestWithParam<std::tuple<Method, SceneCase>> {};

TEST_P(BatchSolverSceneTest, ConvergesToGroundTruth) {
  const auto [method, scene_case] = GetParam();
  auto scene = MakeScene(scene_case);
  const double initial_error = AlignedCentreError(*scene);
  const Summary s = Solve(method, &scene->problem);
  SCOPED_TRACE(s.BriefReport());
  ASSERT_TRUE(s.IsSolutionUsable());
  EXPECT_EQ(s.termination, TerminationType::kConverged);
  ExpectSummaryFilled(s, method, scene->problem);

  // The accuracy requirement: within 0.1% of Ceres LM's final cost.
  const double reference = CeresLmCost(scene_case);
  EXPECT_NEAR(s.final_cost, reference, 1e-3 * reference);

  // At the optimum the residuals are the noise minus what the 665 free
  // parameters absorb: RMS ~ 0.5 sqrt(1 - 665 / (2 * #observations)), about
  // 0.42 px here; [0.35, 0.55] px allows for the sample's spread.
  const double rms = InlierRms(*scene);
  EXPECT_GT(rms, 0.35);
  EXPECT_LT(rms, 0.55);

  // Camera centres after a similarity alignment. The noise limits them: with
  // a free focal length per camera and a cloud of radius 1 seen from 4-6
  // units, distance along the optical axis trades against f, so the optimum
  // itself is ~0.03 away from the truth (measured at Ceres's optimum: 0.032
  // clean, 0.037 with outliers; initial estimate 0.094-0.097). Bounds: 0.5%
  // of the scene size (~12) and half the initial error.
  const double error = AlignedCentreError(*scene);
  EXPECT_LT(error, 5e-3 * SceneSize(*scene)) << "initial error " << initial_error;
  EXPECT_LT(error, 0.5 * initial_error);
}

INSTANTIATE_TEST_SUITE_P(Methods, BatchSolverSceneTest,
                         ::testing::Combine(::testing::ValuesIn(kAllMethods), ::testing::Values(kClean, kOutliers)),
                         [](const auto& test_info) {
                           std::string name = MethodName(std::get<0>(test_info.param));
                           std::replace(name.begin(), name.end(), '-', '_');
                           return name + "_" + std::get<1>(test_info.param).name;
                         });

class BatchSolverMethodTest : public ::testing::TestWithParam<Method> {};

// The callback sees every record (the same values, in order), and returning
// false stops the run: kNoConvergence with "stopped by callback" (summary.h).
// For Ceres this must override its USER_SUCCESS (which would read as converged).
TEST_P(BatchSolverMethodTest, CallbackSeesEveryRecordAndCanStop) {
  const Method method = GetParam();
  {
    auto scene = MakeScene(kOutliers);
    std::vector<IterationRecord> seen;
    const Summary s = Solve(method, &scene->problem, kThreads, [&](const IterationRecord& r) {
      seen.push_back(r);
      return true;
    });
    ASSERT_TRUE(s.IsSolutionUsable()) << s.BriefReport();
    ASSERT_EQ(seen.size(), s.records.size());
    for (size_t i = 0; i < seen.size(); ++i) {
      EXPECT_EQ(seen[i].iteration, s.records[i].iteration);
      EXPECT_EQ(seen[i].cost, s.records[i].cost);
      EXPECT_EQ(seen[i].accepted, s.records[i].accepted);
    }
  }
  {
    auto scene = MakeScene(kOutliers);
    int calls = 0;
    const Summary s = Solve(method, &scene->problem, kThreads, [&](const IterationRecord&) { return ++calls < 2; });
    EXPECT_EQ(calls, 2);
    EXPECT_EQ(s.records.size(), 2u);
    if (IsRise(method)) {
      EXPECT_EQ(s.iterations, 2);
    }
    EXPECT_TRUE(s.IsSolutionUsable());
    EXPECT_EQ(s.termination, TerminationType::kNoConvergence) << s.BriefReport();
    EXPECT_EQ(s.message, "stopped by callback");
    // The estimate is the one after the last recorded iteration.
    EXPECT_NEAR(scene->problem.Cost(1), s.records.back().cost, 1e-9 * s.records.back().cost);
  }
}

// With every camera constant but one, the points and that camera still solve.
TEST_P(BatchSolverMethodTest, SolvesWithAllButOneCameraConstant) {
  const Method method = GetParam();
  auto scene = MakeScene(kClean);
  Problem& problem = scene->problem;
  const int free_camera = scene->ids.cameras[3];
  // Constant cameras at the truth (else the free one absorbs their error).
  for (size_t i = 0; i < scene->ids.cameras.size(); ++i) {
    const int c = scene->ids.cameras[i];
    if (c == free_camera) continue;
    std::copy_n(scene->data.truth.camera(static_cast<int>(i)), 9, problem.mutable_values(c));
    problem.SetConstant(c, true);
  }
  const std::vector<double> before = problem.parameters();
  const Summary s = Solve(method, &problem);
  SCOPED_TRACE(s.BriefReport());
  ASSERT_TRUE(s.IsSolutionUsable());
  EXPECT_EQ(s.termination, TerminationType::kConverged);
  EXPECT_LT(s.final_cost, s.initial_cost);
  for (int c : scene->ids.cameras) {
    const double* now = problem.values(c);
    const double* was = before.data() + problem.parameter_offset(c);
    if (c == free_camera) {
      EXPECT_FALSE(std::equal(now, now + 9, was)) << "the free camera did not move";
      // No gauge left: the free camera's centre comes back towards the truth
      // (initially ~0.1 off; noise-limited at ~0.02, as f trades against depth).
      const Eigen::Vector3d true_centre = BalCameraCenter(scene->data.truth.camera(3));
      EXPECT_LT((BalCameraCenter(now) - true_centre).norm(), 0.05);
      EXPECT_LT((BalCameraCenter(now) - true_centre).norm(), 0.5 * (BalCameraCenter(was) - true_centre).norm());
    } else {
      EXPECT_TRUE(std::equal(now, now + 9, was)) << "constant camera moved";
    }
  }
  EXPECT_LT(InlierRms(*scene), 0.55);
}

// Invalid options: kFailure with a message naming the field, problem untouched.
TEST_P(BatchSolverMethodTest, InvalidOptionsFailWithoutTouchingTheProblem) {
  const Method method = GetParam();
  auto scene = MakeScene(kClean, 4, 30);
  const std::vector<double> before = scene->problem.parameters();
  auto check = [&](const Summary& s, const std::string& field) {
    EXPECT_EQ(s.termination, TerminationType::kFailure) << field;
    EXPECT_FALSE(s.IsSolutionUsable());
    EXPECT_NE(s.message.find(field), std::string::npos) << s.message;
    EXPECT_TRUE(scene->problem.parameters() == before) << field;
  };
  StoppingCriteria bad_stop;
  bad_stop.function_tolerance = 2.0;
  switch (method) {
    case Method::kDogLeg: {
      DogLegOptions o;
      o.initial_radius = -1.0;
      check(SolveDogLeg(o, &scene->problem), "initial_radius");
      o = DogLegOptions();
      o.settings.num_threads = 0;
      check(SolveDogLeg(o, &scene->problem), "num_threads");
      o = DogLegOptions();
      o.settings.stop = bad_stop;
      check(SolveDogLeg(o, &scene->problem), "function_tolerance");
      break;
    }
    case Method::kGaussNewton: {
      GaussNewtonOptions o;
      o.settings.num_threads = 0;
      check(SolveGaussNewton(o, &scene->problem), "num_threads");
      o = GaussNewtonOptions();
      o.settings.stop = bad_stop;
      check(SolveGaussNewton(o, &scene->problem), "function_tolerance");
      break;
    }
    case Method::kLevenbergMarquardt: {
      LevenbergMarquardtOptions o;
      o.settings.num_threads = 0;
      check(SolveLevenbergMarquardt(o, &scene->problem), "num_threads");
      o = LevenbergMarquardtOptions();
      o.settings.stop = bad_stop;
      check(SolveLevenbergMarquardt(o, &scene->problem), "function_tolerance");
      o = LevenbergMarquardtOptions();
      o.initial_lambda = -1.0;
      check(SolveLevenbergMarquardt(o, &scene->problem), "initial_lambda");
      break;
    }
    case Method::kCeresLm:
    case Method::kCeresDogLeg: {
      CeresReferenceOptions o;
      o.stop = bad_stop;
      check(SolveWithCeres(o, &scene->problem), "function_tolerance");
      o = CeresReferenceOptions();
      o.num_threads = 0;
      check(SolveWithCeres(o, &scene->problem), "num_threads");
      break;
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Methods, BatchSolverMethodTest, ::testing::ValuesIn(kAllMethods),
                         [](const auto& test_info) {
                           std::string name = MethodName(test_info.param);
                           std::replace(name.begin(), name.end(), '-', '_');
                           return name;
                         });

// r = x^2 + c over one scalar variable, J = 2x.
class QuadraticFactor final : public Factor {
 public:
  QuadraticFactor(int variable, double c) : Factor(1, {variable}), c_(c) {}
  bool Evaluate(const double* const* values, double* residual, double* const* jacobians) const override {
    const double x = values[0][0];
    residual[0] = x * x + c_;
    if (jacobians != nullptr && jacobians[0] != nullptr) jacobians[0][0] = 2.0 * x;
    return true;
  }

 private:
  double c_;
};

// summary.h / batch_solvers.h: "On kFailure the estimate is left exactly as
// it was before the call" -- also when the failure comes after accepted
// steps. r1 = x^2 + 1, r2 = y^2 - 4 from (1, 1): the first (undamped) GN step
// is (-1, 1.5), accepted by both methods (rho = 0.53 for dog-leg), landing on
// x = 0 exactly where dr1/dx = 0 while g_y != 0; with the regularization off
// the second GN system is singular and the solve fails; the problem must be
// back at (1, 1), not at the first step's (0, 2.5).
TEST(BatchSolverTest, FailureAfterAcceptedStepsRestoresTheEstimate) {
  for (Method method : {Method::kDogLeg, Method::kGaussNewton}) {
    SCOPED_TRACE(MethodName(method));
    Problem problem;
    const double one = 1.0;
    const int x = problem.AddVariable(Manifold::kEuclidean, VariableRole::kOther, &one, 1);
    const int y = problem.AddVariable(Manifold::kEuclidean, VariableRole::kOther, &one, 1);
    problem.AddFactor(std::make_unique<QuadraticFactor>(x, 1.0));
    problem.AddFactor(std::make_unique<QuadraticFactor>(y, -4.0));
    const std::vector<double> before = problem.parameters();
    BatchSettings settings;
    settings.regularization = 0.0;
    settings.max_regularization = 0.0;
    Summary s;
    if (method == Method::kDogLeg) {
      DogLegOptions o;
      o.settings = settings;
      s = SolveDogLeg(o, &problem);
    } else {
      GaussNewtonOptions o;
      o.settings = settings;
      s = SolveGaussNewton(o, &problem);
    }
    SCOPED_TRACE(s.BriefReport());
    ASSERT_EQ(s.termination, TerminationType::kFailure);
    EXPECT_GE(s.records.size(), 1u) << "the failure was expected after an accepted step";
    EXPECT_TRUE(problem.parameters() == before)
        << "estimate after kFailure: (" << problem.parameters()[0] << ", " << problem.parameters()[1] << ")";
  }
}

// One point 1e200 away used to make |x| so large that the relative step test
// |h| <= eps2 (|x| + eps2) held at once: "converged" after one iteration with
// every camera where it started. The test is per variable block now, and the
// value is named in a warning. Reference: the same solve with that point held
// constant (its gradient is 1e-200: it cannot move either way).
TEST(BatchSolverTest, OneAbsurdValueDoesNotFakeConvergence) {
  SyntheticBalOptions options;
  options.num_cameras = 6;
  options.num_points = 120;
  const SyntheticBal scene = MakeSyntheticBal(options);
  BalProblem bal = scene.problem;
  for (int k = 0; k < 3; ++k) bal.point(7)[k] *= 1e200;
  // Gauss-Newton is left out: without a trust region it diverges on this
  // perturbed, unrobust scene with or without the far point.
  for (Method method : {Method::kDogLeg, Method::kLevenbergMarquardt}) {
    SCOPED_TRACE(MethodName(method));
    Problem problem, reference;
    AddBalToProblem(bal, RobustKernel{}, &problem);
    const BalProblemIds ids = AddBalToProblem(bal, RobustKernel{}, &reference);
    reference.SetConstant(ids.points[7], true);
    const Summary s = Solve(method, &problem);
    const Summary r = Solve(method, &reference);
    SCOPED_TRACE(s.BriefReport() + " | reference " + r.BriefReport());
    EXPECT_GT(s.iterations, 3);
    EXPECT_LT(s.final_cost, 0.5 * s.initial_cost);
    EXPECT_NEAR(s.final_cost, r.final_cost, 1e-6 * r.final_cost);
    bool named = false;
    for (const std::string& w : s.warnings) named |= w.find("point 7") != std::string::npos;
    EXPECT_TRUE(named) << "no warning names point 7";
  }
}

// r = atan(x): from x = 3 the Gauss-Newton step (x -> -9.5) is far inside
// the default region (1e4) and increases |r|. Halving delta from 1e4 would
// propose that same step about ten times before the region bites; dog-leg
// goes to the first radius below the step instead, and still converges.
class ArctanFactor final : public Factor {
 public:
  explicit ArctanFactor(int variable) : Factor(1, {variable}) {}
  bool Evaluate(const double* const* values, double* residual, double* const* jacobians) const override {
    const double x = values[0][0];
    residual[0] = std::atan(x);
    if (jacobians != nullptr && jacobians[0] != nullptr) jacobians[0][0] = 1.0 / (1.0 + x * x);
    return true;
  }
};

TEST(BatchSolverTest, DogLegNeverProposesARejectedGaussNewtonStepTwice) {
  for (bool scaling : {true, false}) {
    SCOPED_TRACE(scaling ? "Jacobian scaling" : "no scaling");
    Problem problem;
    const double three = 3.0;
    const int x = problem.AddVariable(Manifold::kEuclidean, VariableRole::kOther, &three, 1);
    problem.AddFactor(std::make_unique<ArctanFactor>(x));
    DogLegOptions o;
    o.settings.jacobian_scaling = scaling;
    const Summary s = SolveDogLeg(o, &problem);
    SCOPED_TRACE(s.BriefReport());
    ASSERT_EQ(s.termination, TerminationType::kConverged);
    EXPECT_LT(std::abs(problem.values(x)[0]), 1e-3);
    ASSERT_GE(s.records.size(), 2u);
    EXPECT_FALSE(s.records[0].accepted) << "the first Gauss-Newton step was expected to overshoot";
    EXPECT_EQ(s.records[0].step_kind, StepKind::kGaussNewton);
    for (size_t i = 1; i < s.records.size(); ++i) {
      const IterationRecord& a = s.records[i - 1];
      const IterationRecord& b = s.records[i];
      EXPECT_FALSE(!a.accepted && a.step_kind == StepKind::kGaussNewton && b.step_kind == StepKind::kGaussNewton &&
                   b.step_norm == a.step_norm)
          << "iteration " << b.iteration << " repeats the rejected step of iteration " << a.iteration;
    }
    // In one dimension the Cauchy point lies on the Gauss-Newton step: the
    // next step is the same direction, cut to the first radius below it.
    EXPECT_NE(s.records[1].step_kind, StepKind::kGaussNewton);
    EXPECT_LT(s.records[1].step_norm, s.records[0].step_norm);
    EXPECT_GE(s.records[1].step_norm, 0.5 * s.records[0].step_norm);
  }
}

// Batch solvers read removed factors as zero rows: the same run as on a
// problem that never had them (to rounding), also when a point loses every
// observation (it has no information: held, like a point no factor touches).
TEST(BatchSolverTest, RemovedFactorsEqualNeverAddedOnes) {
  SyntheticBalOptions options;
  options.num_cameras = 6;
  options.num_points = 120;
  const SyntheticBal scene = MakeSyntheticBal(options);
  const BalProblem& bal = scene.problem;
  // Every observation of point 5, and every seventh observation elsewhere.
  auto gone = [&](int i) { return bal.observations[i].point == 5 || i % 7 == 3; };
  const RobustKernel kernel{LossType::kPseudoHuber, 1.0, KernelMode::kPerBlock};
  Problem removed, never;
  const BalProblemIds ids = AddBalToProblem(bal, kernel, &removed);
  for (int c = 0; c < bal.num_cameras(); ++c) {
    never.AddVariable(Manifold::kBalCamera, VariableRole::kCamera, bal.camera(c), 9);
  }
  for (int p = 0; p < bal.num_points(); ++p) never.AddVariable(Manifold::kEuclidean, VariableRole::kPoint, bal.point(p), 3);
  ASSERT_EQ(removed.num_factors(), static_cast<int>(bal.observations.size()));
  for (int i = 0; i < static_cast<int>(bal.observations.size()); ++i) {
    if (gone(i)) {
      removed.RemoveFactor(i);
      continue;
    }
    const BalObservation& ob = bal.observations[i];
    never.AddFactor(std::make_unique<BalReprojectionFactor>(ids.cameras[ob.camera], ids.points[ob.point],
                                                            Eigen::Vector2d(ob.x, ob.y)),
                    kernel);
  }
  ASSERT_TRUE(removed.factors_of(ids.points[5]).empty());
  for (Method method : {Method::kDogLeg, Method::kLevenbergMarquardt}) {
    SCOPED_TRACE(MethodName(method));
    Problem a, b;
    // Fresh copies per method (the solves move the estimate).
    AddBalToProblem(bal, kernel, &a);
    for (int i = 0; i < removed.num_factors(); ++i) {
      if (removed.IsRemoved(i)) a.RemoveFactor(i);
    }
    for (int v = 0; v < never.num_variables(); ++v) b.AddVariable(never.manifold(v), never.role(v), never.values(v), never.dim(v));
    for (int i = 0; i < static_cast<int>(bal.observations.size()); ++i) {
      if (gone(i)) continue;
      const BalObservation& ob = bal.observations[i];
      b.AddFactor(std::make_unique<BalReprojectionFactor>(ids.cameras[ob.camera], ids.points[ob.point],
                                                          Eigen::Vector2d(ob.x, ob.y)),
                  kernel);
    }
    // A fixed gauge, so that rounding (the parallel sums are chunked by
    // factor count) is not amplified along its near-null directions.
    for (int c : {0, 1}) a.SetConstant(ids.cameras[c], true), b.SetConstant(ids.cameras[c], true);
    const Summary sa = Solve(method, &a), sb = Solve(method, &b);
    SCOPED_TRACE(sa.BriefReport() + " | never added: " + sb.BriefReport());
    ASSERT_TRUE(sa.IsSolutionUsable());
    EXPECT_EQ(sa.termination, sb.termination);
    EXPECT_EQ(sa.iterations, sb.iterations);
    EXPECT_NEAR(sa.final_cost, sb.final_cost, 1e-12 * sb.final_cost);
    double worst = 0.0;
    for (size_t i = 0; i < a.parameters().size(); ++i) {
      worst = std::max(worst, std::abs(a.parameters()[i] - b.parameters()[i]) / (1.0 + std::abs(b.parameters()[i])));
    }
    EXPECT_LE(worst, 1e-9);
    EXPECT_EQ(a.values(ids.points[5])[0], bal.point(5)[0]) << "the point without observations moved";
  }
  // A point emptied on purpose is held, not reported as unobservable.
  Problem emptied;
  AddBalToProblem(bal, kernel, &emptied);
  for (int i = 0; i < static_cast<int>(bal.observations.size()); ++i) {
    if (bal.observations[i].point == 5) emptied.RemoveFactor(i);
  }
  EXPECT_TRUE(emptied.LostAllFactors(ids.points[5]));
  EXPECT_FALSE(emptied.LostAllFactors(ids.points[6]));
  const Summary se = Solve(Method::kDogLeg, &emptied);
  ASSERT_TRUE(se.IsSolutionUsable()) << se.BriefReport();
  for (const std::string& w : se.warnings) {
    EXPECT_EQ(w.find("fewer than 2"), std::string::npos) << w;
    EXPECT_EQ(w.find("touched by no factor"), std::string::npos) << w;
  }
}

TEST(BatchSolverTest, DogLegIsBitwiseDeterministicWithTwoThreads) {
  auto a = MakeScene(kOutliers);
  auto b = MakeScene(kOutliers);
  const Summary sa = Solve(Method::kDogLeg, &a->problem, 2);
  const Summary sb = Solve(Method::kDogLeg, &b->problem, 2);
  ASSERT_TRUE(sa.IsSolutionUsable());
  EXPECT_TRUE(a->problem.parameters() == b->problem.parameters());
  EXPECT_EQ(sa.final_cost, sb.final_cost);
  ASSERT_EQ(sa.records.size(), sb.records.size());
  for (size_t i = 0; i < sa.records.size(); ++i) {
    EXPECT_EQ(sa.records[i].cost, sb.records[i].cost);
    EXPECT_EQ(sa.records[i].rho, sb.records[i].rho);
    EXPECT_EQ(sa.records[i].radius, sb.records[i].radius);
  }
}

TEST(BatchSolverTest, PaperPresetConverges) {
  auto scene = MakeScene(kOutliers);
  DogLegOptions options = DogLegOptions::PaperPreset();
  EXPECT_EQ(options.initial_radius, 1.0);
  EXPECT_EQ(options.settings.stop.max_iterations, 500);
  EXPECT_FALSE(options.settings.stop.relative_parameter_tolerance);  // iSAM 1.6's |h| <= eps2.
  options.settings.num_threads = kThreads;
  options.settings.stop.relative_parameter_tolerance = true;
  const Summary s = SolveDogLeg(options, &scene->problem);
  SCOPED_TRACE(s.BriefReport());
  ASSERT_TRUE(s.IsSolutionUsable());
  EXPECT_EQ(s.termination, TerminationType::kConverged);
  EXPECT_EQ(s.iterations, static_cast<int>(s.records.size()));
  // Algorithm 3 line 9 with eps2 = 0.01 relative. Against the whole |x|,
  // which the focal lengths dominate (8 x ~500 px, |x| ~ 1.4e3), the first
  // trust-region-limited step (|h| = Delta_0 = 1) passed and the run stopped
  // at the initial estimate. Tested per variable block, each block's step
  // must be 1% of that block: the run moves, and still stops well short of
  // the optimum (a 1% relative step is a loose test).
  EXPECT_GE(s.iterations, 1);
  EXPECT_NE(s.message.find("parameter tolerance"), std::string::npos) << s.message;
  EXPECT_LT(s.final_cost, 0.5 * s.initial_cost);

  // With eps2 absolute (the preset, as iSAM 1.6 applies it) or off, the
  // paper's settings converge near the optimum (eps1 = 0.01 on |g|_inf stops
  // early in objective terms: a 1% bound).
  const double reference = CeresLmCost(kOutliers);
  for (const double eps2 : {0.01, 0.0}) {
    auto fresh = MakeScene(kOutliers);
    options.settings.stop.relative_parameter_tolerance = false;
    options.settings.stop.parameter_tolerance = eps2;
    const Summary t = SolveDogLeg(options, &fresh->problem);
    SCOPED_TRACE(t.BriefReport());
    ASSERT_TRUE(t.IsSolutionUsable());
    EXPECT_EQ(t.termination, TerminationType::kConverged);
    EXPECT_GE(t.iterations, 1);
    EXPECT_NEAR(t.final_cost, reference, 1e-2 * reference);
  }
}

TEST(BatchSolverTest, PaperPresetsOfGaussNewtonAndLevenbergMarquardt) {
  const GaussNewtonOptions gn = GaussNewtonOptions::PaperPreset();
  const LevenbergMarquardtOptions lm = LevenbergMarquardtOptions::PaperPreset();
  const DogLegOptions dl = DogLegOptions::PaperPreset();
  for (const BatchSettings* s : {&gn.settings, &lm.settings}) {
    EXPECT_EQ(s->stop.gradient_tolerance, dl.settings.stop.gradient_tolerance);
    EXPECT_EQ(s->stop.parameter_tolerance, dl.settings.stop.parameter_tolerance);
    EXPECT_EQ(s->stop.residual_tolerance, dl.settings.stop.residual_tolerance);
    EXPECT_EQ(s->stop.max_iterations, 500);
  }
  EXPECT_EQ(lm.initial_lambda, 1e-6);
  EXPECT_EQ(lm.lambda_factor, 10.0);
  EXPECT_TRUE(gn.Validate().ok());
  EXPECT_TRUE(lm.Validate().ok());
  EXPECT_TRUE(dl.Validate().ok());
}

TEST(SummaryTest, DefaultSaysNotRun) {
  const Summary s;
  EXPECT_EQ(s.message, "Solve() was not called");
  EXPECT_FALSE(s.IsSolutionUsable());
  EXPECT_EQ(s.termination, TerminationType::kFailure);
  EXPECT_EQ(s.iterations, -1);
  EXPECT_EQ(s.accepted_steps, -1);
  EXPECT_EQ(s.linear_solves, -1);
  EXPECT_TRUE(s.records.empty());
  EXPECT_NE(s.BriefReport().find("Solve() was not called"), std::string::npos);
  EXPECT_STREQ(TerminationTypeName(TerminationType::kConverged), "converged");
  EXPECT_STREQ(StepKindName(StepKind::kBlend), "blend");
}

}  // namespace
}  // namespace rise
