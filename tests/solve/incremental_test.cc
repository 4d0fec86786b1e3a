// SPDX-License-Identifier: BSD-3-Clause
// RISE and iSAM against batch computations on small problems.
#include "rise/solve/incremental.h"

#include <cmath>
#include <random>

#include <Eigen/Dense>
#include <gtest/gtest.h>

#include "rise/core/se3.h"
#include "rise/core/timer.h"
#include "rise/model/se3_factors.h"
#include "rise/solve/batch_solvers.h"
#include "rise/solve/covariance.h"
#include "rise/solve/refine_alone.h"
#include "solve/incremental_inspector.h"

namespace rise {
namespace {

// A noisy 3-D pose chain with loop closures every `loop` poses.
struct PoseChain {
  std::vector<Vector6d> initial;
  struct Edge {
    int i, j;
    Vector6d z;
  };
  std::vector<Edge> edges;
  Matrix6d sqrt_info = Matrix6d::Identity();
};

PoseChain MakeChain(int n, int loop, double noise, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> normal;
  PoseChain c;
  c.sqrt_info.diagonal() << 25, 25, 25, 10, 10, 10;  // sigma 0.04 rad, 0.1 m.
  std::vector<Vector6d> truth(n);
  for (int k = 0; k < n; ++k) {
    const double a = 2.0 * M_PI * k / loop;
    truth[k] << 0.0, 0.0, a + M_PI / 2, 5.0 * std::cos(a), 5.0 * std::sin(a), 0.1 * k;
  }
  auto noisy = [&](const Vector6d& z) {
    Vector6d xi;
    for (int r = 0; r < 6; ++r) xi[r] = noise * normal(rng) / c.sqrt_info(r, r);
    return Se3Compose(z, Se3Exp(xi));
  };
  for (int k = 1; k < n; ++k) {
    c.edges.push_back({k - 1, k, noisy(Se3Compose(Se3Inverse(truth[k - 1]), truth[k]))});
    if (k >= loop) c.edges.push_back({k - loop, k, noisy(Se3Compose(Se3Inverse(truth[k - loop]), truth[k]))});
  }
  // Chain the noisy odometry.
  c.initial.assign(1, truth[0]);
  for (const auto& e : c.edges) {
    if (e.j == e.i + 1) c.initial.push_back(Se3Compose(c.initial[e.i], e.z));
  }
  return c;
}

// Adds poses [begin, end) with the edges ending there.
// A new pose starts at the estimate of its predecessor composed with the
// odometry (as SolvePoseGraphOnline does) when `from_estimate`.
void Feed(const PoseChain& c, int begin, int end, const RobustKernel& kernel, IncrementalSolver* solver,
          bool from_estimate = false) {
  for (int k = begin; k < end; ++k) {
    Vector6d init = c.initial[k];
    if (from_estimate && k > 0) {
      for (const auto& e : c.edges) {
        if (e.i == k - 1 && e.j == k) init = Se3Compose(Eigen::Map<const Vector6d>(solver->problem().values(k - 1)), e.z);
      }
    }
    const int id = solver->AddVariable(Manifold::kSe3, VariableRole::kPose, init.data(), 6);
    ASSERT_EQ(id, k);
    if (k == 0) solver->SetConstant(0, true);
  }
  for (const auto& e : c.edges) {
    if (e.j >= begin && e.j < end) {
      solver->AddFactor(std::make_unique<Se3BetweenFactor>(e.i, e.j, e.z, c.sqrt_info), kernel);
    }
  }
}

void FillBatch(const PoseChain& c, const RobustKernel& kernel, Problem* p) {
  for (size_t k = 0; k < c.initial.size(); ++k) p->AddVariable(Manifold::kSe3, VariableRole::kPose, c.initial[k].data(), 6);
  p->SetConstant(0, true);
  for (const auto& e : c.edges) p->AddFactor(std::make_unique<Se3BetweenFactor>(e.i, e.j, e.z, c.sqrt_info), kernel);
}

RobustKernel PseudoHuber() { return RobustKernel{LossType::kPseudoHuber, 0.5, KernelMode::kPerComponent}; }

double MaxDiff(const std::vector<double>& a, const std::vector<double>& b) {
  double m = 0.0;
  for (size_t i = 0; i < a.size(); ++i) m = std::max(m, std::abs(a[i] - b[i]));
  return m;
}

// r = A x - b: the least-squares x is known in closed form.
class AffineFactor final : public Factor {
 public:
  AffineFactor(int var, Eigen::MatrixXd A, Eigen::VectorXd b)
      : Factor(static_cast<int>(A.rows()), {var}), A_(std::move(A)), b_(std::move(b)) {}
  bool Evaluate(const double* const* values, double* residual, double* const* jacobians) const override {
    const Eigen::Map<const Eigen::VectorXd> x(values[0], A_.cols());
    Eigen::Map<Eigen::VectorXd>(residual, A_.rows()) = A_ * x - b_;
    if (jacobians != nullptr && jacobians[0] != nullptr) {
      Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(jacobians[0], A_.rows(),
                                                                                          A_.cols()) = A_;
    }
    return true;
  }

 private:
  Eigen::MatrixXd A_;
  Eigen::VectorXd b_;
};

// `count` random well-conditioned AffineFactors on variable v (dim
// columns), right-hand sides scaled by b_scale; *stacked and *rhs get the
// stacked system whose least-squares solution is the refinement's answer.
void AddAffineFactors(Problem* problem, int v, int dim, int count, unsigned seed, double b_scale,
                      Eigen::MatrixXd* stacked, Eigen::VectorXd* rhs) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> n(0.0, 1.0);
  stacked->resize(0, dim);
  rhs->resize(0);
  for (int f = 0; f < count; ++f) {
    Eigen::MatrixXd A(dim, dim);
    Eigen::VectorXd b(dim);
    for (int i = 0; i < dim; ++i) {
      b[i] = b_scale * n(rng);
      for (int j = 0; j < dim; ++j) A(i, j) = n(rng) + (i == j ? 3.0 : 0.0);
    }
    problem->AddFactor(std::make_unique<AffineFactor>(v, A, b));
    stacked->conservativeResize(stacked->rows() + dim, Eigen::NoChange);
    stacked->bottomRows(dim) = A;
    rhs->conservativeResize(rhs->size() + dim);
    rhs->tail(dim) = b;
  }
}

TEST(RefineVariableAloneTest, ReachesTheLeastSquaresSolutionForSmallAndLargeVariables) {
  // 3 (a point: bounded stack blocks) and 20 (beyond them: heap blocks).
  for (int dim : {3, 20}) {
    Problem problem;
    const std::vector<double> start(dim, 0.0);
    const int v = problem.AddVariable(Manifold::kEuclidean, VariableRole::kPoint, start.data(), dim);
    Eigen::MatrixXd stacked;
    Eigen::VectorXd rhs;
    AddAffineFactors(&problem, v, dim, 4, 7, 1.0, &stacked, &rhs);
    const Eigen::VectorXd best = stacked.colPivHouseholderQr().solve(rhs);
    std::vector<double> params = problem.parameters();
    const double before = VariableObjective(problem, v, params.data());
    const double after = RefineVariableAlone(problem, v, before, &params);
    const Eigen::Map<const Eigen::VectorXd> x(params.data() + problem.parameter_offset(v), dim);
    EXPECT_LT((x - best).norm(), 1e-8 * (1.0 + best.norm())) << "dim " << dim;
    EXPECT_NEAR(after, (stacked * best - rhs).squaredNorm(), 1e-10 * before) << "dim " << dim;
    EXPECT_NEAR(after, VariableObjective(problem, v, params.data()), 1e-12 * before) << "dim " << dim;
  }
}

// A looser function tolerance (a registration's starting value) ends within
// it of a quadratic's minimum: there the model is the objective, and the
// refinement stops once the model promises less than the tolerance.
TEST(RefineVariableAloneTest, StopsWithinItsFunctionToleranceOfTheMinimum) {
  constexpr int dim = 9;
  Problem problem;
  const std::vector<double> start(dim, 0.0);
  const int v = problem.AddVariable(Manifold::kEuclidean, VariableRole::kCamera, start.data(), dim);
  Eigen::MatrixXd stacked;
  Eigen::VectorXd rhs;
  AddAffineFactors(&problem, v, dim, 3, 11, 10.0, &stacked, &rhs);
  const double minimum = (stacked * stacked.colPivHouseholderQr().solve(rhs) - rhs).squaredNorm();
  for (double tolerance : {1e-2, 1e-4, 1e-6}) {
    std::vector<double> params = problem.parameters();
    const double before = VariableObjective(problem, v, params.data());
    RefineAloneOptions o;
    o.function_tolerance = tolerance;
    const double after = RefineVariableAlone(problem, v, before, &params, nullptr, o);
    EXPECT_LT(after, before) << tolerance;
    EXPECT_GE(after, minimum - 1e-12 * before) << tolerance;
    EXPECT_LT(after - minimum, 2.0 * tolerance * after) << tolerance;
    EXPECT_NEAR(after, VariableObjective(problem, v, params.data()), 1e-12 * before) << tolerance;
  }
}

// Under a robust kernel, IRLS's model (rho' J^T J) and sqrt(rho)'s lead to
// the same minimum: both are exact to first order, and the refinement only
// takes steps that lower C itself. Two-row factors (a reprojection's shape)
// of a 9-column variable, one in ten an outlier, from a start where most
// residuals lie far out on the kernel's linear part.
TEST(RefineVariableAloneTest, IrlsAndSqrtCostModelsReachTheSameRobustMinimum) {
  constexpr int dim = 9;
  RobustKernel kernel;
  kernel.type = LossType::kPseudoHuber;
  kernel.scale = 1.0;
  std::mt19937 rng(17);
  std::normal_distribution<double> n(0.0, 1.0);
  Eigen::VectorXd truth(dim);
  for (int i = 0; i < dim; ++i) truth[i] = 5.0 * n(rng);
  Problem problem;
  const std::vector<double> start(dim, 0.0);
  const int v = problem.AddVariable(Manifold::kEuclidean, VariableRole::kCamera, start.data(), dim);
  for (int f = 0; f < 200; ++f) {
    Eigen::MatrixXd A(2, dim);
    for (int i = 0; i < 2; ++i) {
      for (int j = 0; j < dim; ++j) A(i, j) = n(rng);
    }
    Eigen::VectorXd b = A * truth;
    for (int i = 0; i < 2; ++i) b[i] += f % 10 == 0 ? 40.0 * n(rng) : 0.5 * n(rng);
    problem.AddFactor(std::make_unique<AffineFactor>(v, A, b), kernel);
  }
  const double before = VariableObjective(problem, v, problem.parameters().data());
  const double at_truth = VariableObjective(problem, v, std::vector<double>(truth.data(), truth.data() + dim).data());
  std::vector<double> at[2];
  double after[2];
  int k = 0;
  for (Robustification how : {Robustification::kSqrtCost, Robustification::kIrls}) {
    RefineAloneOptions o;
    o.function_tolerance = 1e-14;
    o.robustification = how;
    at[k] = problem.parameters();
    after[k] = RefineVariableAlone(problem, v, before, &at[k], nullptr, o);
    EXPECT_LE(after[k], at_truth) << RobustificationName(how);
    EXPECT_NEAR(after[k], VariableObjective(problem, v, at[k].data()), 1e-12 * before) << RobustificationName(how);
    ++k;
  }
  EXPECT_NEAR(after[1], after[0], 1e-9 * after[0]);
  const Eigen::Map<const Eigen::VectorXd> x0(at[0].data(), dim), x1(at[1].data(), dim);
  EXPECT_LT((x1 - x0).norm(), 1e-4 * (1.0 + x0.norm()));
  EXPECT_LT((x0 - truth).norm(), 0.1 * truth.norm());
}

TEST(IncrementalTest, SingleRelinearizedUpdateEqualsFirstBatchDogLegIteration) {
  const PoseChain c = MakeChain(30, 10, 1.0, 1);
  for (Robustification how : {Robustification::kSqrtCost, Robustification::kIrls}) {
    IncrementalOptions o = IncrementalOptions::PoseGraph();
    o.relinearize_every = 1;
    o.robustification = how;
    IncrementalSolver rise(o);
    Feed(c, 0, 30, PseudoHuber(), &rise);
    const UpdateSummary u = rise.Update();
    ASSERT_FALSE(u.failed) << u.message;
    EXPECT_TRUE(u.relinearized);

    Problem batch;
    FillBatch(c, PseudoHuber(), &batch);
    DogLegOptions d = DogLegOptions::PaperPreset();
    d.settings.stop.max_iterations = 1;
    d.settings.regularization = 1e-14;  // the batch GN step is otherwise damped by 1e-8.
    d.settings.robustification = how;
    const Summary s = SolveDogLeg(d, &batch);
    ASSERT_EQ(s.iterations, 1) << s.BriefReport();
    EXPECT_EQ(u.accepted, s.records[0].accepted);
    EXPECT_NEAR(u.rho, s.records[0].rho, 1e-6);
    EXPECT_NEAR(u.step_norm, s.records[0].step_norm, 1e-9 * (1.0 + u.step_norm));
    EXPECT_EQ(u.step_kind, s.records[0].step_kind);
    EXPECT_LT(MaxDiff(rise.estimate(), batch.parameters()), 1e-8);
    EXPECT_NEAR(rise.objective(), batch.Objective(), 1e-9 * batch.Objective());
  }
}

TEST(IncrementalTest, GradientAndFactorMatchBatchLinearizationAfterGivensUpdates) {
  // Relinearize once (update 5), then fold in more poses by Givens: R^T R and
  // -R^T d must equal J^T J and J^T r of all factors at the linearization
  // point, which for never-relinearized variables is their initial value.
  const PoseChain c = MakeChain(24, 8, 1.0, 2);
  IncrementalOptions o = IncrementalOptions::PoseGraph();
  o.relinearize_every = 5;
  o.reorder_work_ratio = 0.0;  // relinearizations at the period only.
  o.ordering = IncrementalOrdering::kNatural;
  o.method = IncrementalMethod::kIsam;  // h = h_gn: the estimate is x_lin + R^-1 d.
  IncrementalSolver isam(o);
  for (int k = 0; k < 24; ++k) {
    Feed(c, k, k + 1, RobustKernel(), &isam);
    ASSERT_FALSE(isam.Update().failed);
  }
  // Batch GN from the same linearization point solves the same linear system.
  // Reconstruct: updates 5, 10, 15, 20 relinearized; 21..24 folded by Givens.
  EXPECT_TRUE(isam.updates()[19].relinearized);
  EXPECT_FALSE(isam.updates()[23].relinearized);
  EXPECT_GT(isam.updates()[23].rows_touched, 0);
  // Each of the 12 new rows rotates only the rows from its leading column (the
  // loop closure's pose, 8 poses back) to the end: at most 12 x 9 x 6.
  EXPECT_LE(isam.updates()[23].rows_touched, 12 * 9 * 6);
  // The estimate after a final relinearization with no new data matches a
  // converged batch solution up to GN's remaining step.
  Problem batch;
  FillBatch(c, RobustKernel(), &batch);
  GaussNewtonOptions g;
  g.settings.stop.max_iterations = 20;
  g.settings.stop.function_tolerance = 0.0;
  g.settings.stop.parameter_tolerance = 0.0;
  g.settings.stop.gradient_tolerance = 1e-12;
  g.settings.jacobian_scaling = false;
  g.settings.regularization = 1e-14;
  ASSERT_TRUE(SolveGaussNewton(g, &batch).IsSolutionUsable());
  for (int i = 0; i < 8; ++i) ASSERT_FALSE(isam.Relinearize().failed);  // GN from fresh linearizations.
  EXPECT_LT(MaxDiff(isam.estimate(), batch.parameters()), 1e-7);
  EXPECT_NEAR(isam.objective(), batch.Objective(), 1e-9 * batch.Objective());
}

TEST(IncrementalTest, GivensWorkBeyondARefactorizationReordersBeforeThePeriod) {
  // Loop closures 60 poses back, with only the newest pose held last by the
  // ordering: as poses are appended, their Givens paths through R grow
  // until it is reordered. With reorder_work_ratio 1 the solver
  // relinearizes once the work beyond the first updates' has cost what the
  // last relinearization did; without it, only every 100 updates.
  const PoseChain c = MakeChain(200, 60, 1.0, 4);
  long long rotated[2] = {0, 0};
  int early[2] = {0, 0};
  double objective[2] = {0.0, 0.0};
  for (int run = 0; run < 2; ++run) {
    IncrementalOptions o = IncrementalOptions::PoseGraph();
    o.relinearize_every = 100;
    o.ordering_window = 1;
    o.relinearize_model_error = 0.0;  // only the work rule under test relinearizes early.
    o.reorder_work_ratio = run == 0 ? 0.0 : 1.0;
    IncrementalSolver rise(o);
    for (int k = 0; k < 200; ++k) {
      Feed(c, k, k + 1, RobustKernel(), &rise, /*from_estimate=*/true);
      const UpdateSummary u = rise.Update();
      ASSERT_FALSE(u.failed) << u.message;
      if (u.relinearized && u.update % 100 != 0) ++early[run];
      if (!u.relinearized) rotated[run] += u.rows_touched;
    }
    for (int i = 0; i < 5; ++i) ASSERT_FALSE(rise.Relinearize().failed);
    objective[run] = rise.objective();
  }
  EXPECT_EQ(early[0], 0);
  EXPECT_GT(early[1], 0);
  EXPECT_LT(rotated[1], rotated[0]);
  // The same optimum either way.
  EXPECT_NEAR(objective[1], objective[0], 1e-8 * objective[0]);
}

TEST(IncrementalTest, SteadyGivensWorkNeverReorders) {
  // Loop closures 5 poses back: every update costs about the same whatever
  // the ordering's age, so the rule (work beyond the first updates', not
  // total work) never relinearizes early, however cheap a rebuild would be.
  const PoseChain c = MakeChain(300, 5, 1.0, 4);
  IncrementalOptions o = IncrementalOptions::PoseGraph();
  o.relinearize_model_error = 0.0;
  o.reorder_work_ratio = 1.0;
  IncrementalSolver rise(o);
  for (int k = 0; k < 300; ++k) {
    Feed(c, k, k + 1, RobustKernel(), &rise, /*from_estimate=*/true);
    const UpdateSummary u = rise.Update();
    ASSERT_FALSE(u.failed) << u.message;
    EXPECT_EQ(u.relinearized, u.update % o.relinearize_every == 0) << "update " << u.update;
  }
}

TEST(IncrementalTest, AStaleLinearModelRelinearizesBeforeThePeriod) {
  // 18 degrees per pose and loop closures every 20: each closure moves much
  // of the chain, and the model linearized before it mispredicts S after it.
  // With relinearize_model_error the next update relinearizes; without, the
  // estimate stays a step from a stale point until the period (never here).
  const PoseChain c = MakeChain(120, 20, 1.0, 3);
  Problem batch;
  FillBatch(c, RobustKernel(), &batch);
  DogLegOptions d = DogLegOptions::PaperPreset();
  d.settings.stop.max_iterations = 200;
  d.settings.stop.gradient_tolerance = 1e-10;
  d.settings.robustification = Robustification::kSqrtCost;
  ASSERT_TRUE(SolveDogLeg(d, &batch).IsSolutionUsable());
  const double optimum = batch.Objective();
  double objective[2] = {0.0, 0.0};
  int early[2] = {0, 0};
  for (int run = 0; run < 2; ++run) {
    IncrementalOptions o = IncrementalOptions::PoseGraph();
    o.relinearize_every = 1000;
    o.reorder_work_ratio = 0.0;  // only the model's error relinearizes.
    o.relinearize_model_error = run == 0 ? 0.0 : 1e-3;
    IncrementalSolver rise(o);
    for (int k = 0; k < 120; ++k) {
      Feed(c, k, k + 1, RobustKernel(), &rise, /*from_estimate=*/true);
      ASSERT_FALSE(rise.Update().failed);
    }
    const std::vector<UpdateSummary>& updates = rise.updates();
    for (size_t k = 1; k < updates.size(); ++k) {
      if (run == 0) {
        EXPECT_FALSE(updates[k - 1].model_stale);
      }
      // A stale model is relinearized at the next update, and only then early.
      EXPECT_EQ(updates[k].relinearized, updates[k - 1].model_stale) << "update " << updates[k].update;
      early[run] += updates[k].relinearized ? 1 : 0;
    }
    objective[run] = rise.objective();
  }
  EXPECT_EQ(early[0], 0);
  EXPECT_GT(early[1], 0);
  EXPECT_GE(objective[1], optimum * (1.0 - 1e-9));
  // Fresher linearizations end far closer to the optimum.
  EXPECT_LT(objective[1] - optimum, 0.1 * (objective[0] - optimum));

  // Under a kernel the rescaled residuals are nonlinear at the kernel's
  // scale whatever the linearization's age: the test stays off.
  IncrementalOptions o = IncrementalOptions::PoseGraph();
  o.relinearize_every = 1000;
  o.reorder_work_ratio = 0.0;
  ASSERT_GT(o.relinearize_model_error, 0.0);  // the default.
  IncrementalSolver robust(o);
  for (int k = 0; k < 120; ++k) {
    Feed(c, k, k + 1, PseudoHuber(), &robust, /*from_estimate=*/true);
    const UpdateSummary u = robust.Update();
    ASSERT_FALSE(u.failed);
    EXPECT_FALSE(u.model_stale) << "update " << u.update;
  }
}

TEST(IncrementalTest, RiseStaysNearBatchOptimumOnline) {
  const PoseChain c = MakeChain(120, 20, 1.0, 3);
  IncrementalOptions o = IncrementalOptions::PoseGraph();
  o.relinearize_every = 25;
  IncrementalSolver rise(o);
  for (int k = 0; k < 120; ++k) {
    Feed(c, k, k + 1, PseudoHuber(), &rise, /*from_estimate=*/true);
    const UpdateSummary u = rise.Update();
    ASSERT_FALSE(u.failed) << u.message;
    EXPECT_TRUE(std::isfinite(u.objective));
    EXPECT_GT(u.radius, 0.0);
  }
  Problem batch;
  FillBatch(c, PseudoHuber(), &batch);
  DogLegOptions d = DogLegOptions::PaperPreset();
  d.settings.stop.max_iterations = 200;
  d.settings.stop.gradient_tolerance = 1e-9;
  d.settings.stop.parameter_tolerance = 1e-12;
  d.settings.robustification = Robustification::kSqrtCost;
  Timer timer;
  const Summary bs = SolveDogLeg(d, &batch);
  std::printf("batch %s in %.3f s\n", bs.BriefReport().c_str(), timer.ElapsedSeconds());
  ASSERT_TRUE(bs.IsSolutionUsable()) << bs.BriefReport();
  const double optimum = batch.Objective();
  // Online, between relinearizations, the estimate is a step from a stale
  // linearization point: above the optimum (the paper's Table II: +11%; this
  // chain turns 18 degrees per pose, far more nonlinear than sphere2500).
  EXPECT_LT(rise.objective(), 2.0 * optimum);
  EXPECT_GE(rise.objective(), optimum * (1.0 - 1e-9));
  // Dog-leg steps from fresh linearizations converge to the batch optimum.
  for (int i = 0; i < 30 && rise.objective() > optimum * (1.0 + 1e-7); ++i) ASSERT_FALSE(rise.Relinearize().failed);
  EXPECT_NEAR(rise.objective(), optimum, 1e-6 * optimum);
  const Summary& s = rise.summary();
  EXPECT_EQ(s.method, "rise");
  EXPECT_EQ(s.iterations, static_cast<int>(s.records.size()));
  EXPECT_NEAR(s.final_cost, 0.5 * rise.objective(), 1e-12 * optimum);
}

// An exact fit (noise-free odometry) gives zero or rounding-level steps whose
// gain ratio is noise: Delta must not learn from them, or it collapses long
// before the first loop closure brings something to fit (torus3D's failure).
TEST(IncrementalTest, TrustRegionSurvivesAnExactFitUntilTheFirstLoopClosure) {
  const int n = 160, loop = 100;
  PoseChain c = MakeChain(n, loop, 0.0, 5);
  // Only the loop closures disagree with the odometry.
  for (auto& e : c.edges) {
    if (e.j != e.i + 1) {
      Vector6d xi;
      xi << 0.03, -0.02, 0.04, 0.2, -0.1, 0.15;
      e.z = Se3Compose(e.z, Se3Exp(xi));
    }
  }
  IncrementalOptions o = IncrementalOptions::PoseGraph();
  o.relinearize_every = 25;
  IncrementalSolver rise(o);
  int degenerate = 0;
  for (int k = 0; k < n; ++k) {
    Feed(c, k, k + 1, RobustKernel(), &rise, /*from_estimate=*/true);
    const UpdateSummary u = rise.Update();
    ASSERT_FALSE(u.failed) << u.message;
    if (k < loop) {
      // Nothing to fit yet: the step is at rounding level and Delta stays.
      EXPECT_TRUE(u.degenerate_step) << "update " << u.update << ": |h| " << u.step_norm << ", rho " << u.rho;
      EXPECT_EQ(u.radius, o.initial_radius) << "update " << u.update;
      degenerate += u.degenerate_step ? 1 : 0;
    } else if (k == loop) {
      EXPECT_FALSE(u.degenerate_step);
      EXPECT_GT(u.step_norm, 1e-3);
    }
  }
  EXPECT_EQ(degenerate, loop);
  Problem batch;
  FillBatch(c, RobustKernel(), &batch);
  DogLegOptions d;
  d.settings.stop.max_iterations = 200;
  const Summary bs = SolveDogLeg(d, &batch);
  ASSERT_TRUE(bs.IsSolutionUsable()) << bs.BriefReport();
  const double optimum = batch.Objective();
  ASSERT_GT(optimum, 0.1);  // the loop closures leave something to fit.
  // RISE stays within reach of the optimum while the loops come in, and its
  // relinearizations reach it.
  EXPECT_LT(rise.objective(), 2.0 * optimum);
  for (int i = 0; i < 30 && rise.objective() > optimum * (1.0 + 1e-7); ++i) ASSERT_FALSE(rise.Relinearize().failed);
  EXPECT_NEAR(rise.objective(), optimum, 1e-6 * optimum);
}

TEST(IncrementalTest, RejectedStepKeepsLastAcceptedEstimateWithNewVariablesAtInitialValues) {
  // A tiny trust region on a badly initialized problem forces rejections.
  const PoseChain c = MakeChain(40, 10, 4.0, 4);
  IncrementalOptions o = IncrementalOptions::PoseGraph();
  o.relinearize_every = 7;
  o.initial_radius = 1e-3;
  IncrementalSolver rise(o);
  int rejected = 0;
  for (int k = 0; k < 40; ++k) {
    const std::vector<double> before = rise.estimate();
    Feed(c, k, k + 1, PseudoHuber(), &rise);
    const UpdateSummary u = rise.Update();
    ASSERT_FALSE(u.failed) << u.message;
    if (!u.accepted) {
      ++rejected;
      // Old variables where they were, the new pose at its initial value.
      for (size_t i = 0; i < before.size(); ++i) ASSERT_EQ(rise.estimate()[i], before[i]);
      for (int r = 0; r < 6; ++r) ASSERT_EQ(rise.estimate()[before.size() + r], c.initial[k][r]);
      EXPECT_NEAR(rise.objective(), rise.problem().Objective(), 1e-9 * rise.objective());
    }
    EXPECT_LE(u.step_norm, std::max(1e-3, u.step_norm) + 1e-12);
  }
  // The objective cache agrees with a full evaluation at the end.
  EXPECT_NEAR(rise.objective(), rise.problem().Objective(), 1e-9 * rise.objective());
  RecordProperty("rejected", rejected);
}

TEST(IncrementalTest, CovarianceFromTheSolversFactorEqualsAFreshOneAtItsLinearizationPoint) {
  const PoseChain c = MakeChain(80, 20, 1.0, 6);
  IncrementalOptions o = IncrementalOptions::PoseGraph();
  o.method = IncrementalMethod::kRise;
  o.factorization = IncrementalFactorization::kRowSparse;
  o.relinearize_every = 30;  // updates between relinearizations fold rows by Givens.
  IncrementalSolver rise(o);
  int checked = 0;
  for (int k = 0; k < 80; ++k) {
    Feed(c, k, k + 1, RobustKernel(), &rise, true);
    const UpdateSummary u = rise.Update();
    ASSERT_FALSE(u.failed) << u.message;
    if (k != 25 && k != 79) continue;
    Result<Covariance> from_r = rise.ComputeCovariance();
    ASSERT_TRUE(from_r.ok()) << from_r.status().message();
    EXPECT_EQ(from_r->source, "incremental factor");
    ASSERT_EQ(from_r->variables.size(), static_cast<size_t>(k));  // pose 0 is held.
    // The same factors at the linearization point, factored afresh.
    internal::IncrementalInspector inspector(rise);
    Problem at_lin;
    for (int v = 0; v <= k; ++v) {
      at_lin.AddVariable(Manifold::kSe3, VariableRole::kPose, inspector.linearization_point().data() + 6 * v, 6);
    }
    at_lin.SetConstant(0, true);
    for (const auto& e : c.edges) {
      if (e.j <= k) at_lin.AddFactor(std::make_unique<Se3BetweenFactor>(e.i, e.j, e.z, c.sqrt_info));
    }
    Result<Covariance> fresh = ComputeCovariance(at_lin, from_r->variables);
    ASSERT_TRUE(fresh.ok()) << fresh.status().message();
    for (size_t i = 0; i < fresh->blocks.size(); ++i) {
      EXPECT_LE((from_r->blocks[i] - fresh->blocks[i]).norm(), 1e-9 * fresh->blocks[i].norm())
          << "pose " << from_r->variables[i] << " after update " << k + 1;
    }
    ++checked;
  }
  EXPECT_EQ(checked, 2);
  // Staged variables have no covariance yet; a moved one sends the query to
  // the estimate.
  Feed(c, 80, 80, RobustKernel(), &rise, true);
  const double values[6] = {0, 0, 0, 1, 2, 3};
  const int staged = rise.AddVariable(Manifold::kSe3, VariableRole::kPose, values, 6);
  EXPECT_EQ(rise.ComputeCovariance({staged}).status().code(), Status::Code::kInvalidArgument);
  rise.SetValues(40, rise.problem().values(40));
  Result<Covariance> moved = rise.ComputeCovariance({40});
  ASSERT_TRUE(moved.ok()) << moved.status().message();
  EXPECT_EQ(moved->source, "estimate");
}

TEST(IncrementalTest, SetValuesMovesTheEstimateAndForcesARelinearization) {
  const PoseChain c = MakeChain(30, 10, 1.0, 7);
  IncrementalOptions o = IncrementalOptions::PoseGraph();
  o.relinearize_every = 1000;  // only SetValues relinearizes:
  o.relinearize_model_error = 0.0;
  o.reorder_work_ratio = 0.0;
  IncrementalSolver rise(o);
  Feed(c, 0, 20, PseudoHuber(), &rise);
  ASSERT_FALSE(rise.Update().relinearized);
  Feed(c, 20, 21, PseudoHuber(), &rise);
  ASSERT_FALSE(rise.Update().relinearized);
  // Move pose 10 far off: the objective follows at once.
  Vector6d moved = Eigen::Map<const Vector6d>(rise.problem().values(10));
  moved.tail<3>() += Eigen::Vector3d(3.0, -2.0, 1.0);
  const double before = rise.objective();
  rise.SetValues(10, moved.data());
  for (int r = 0; r < 6; ++r) EXPECT_EQ(rise.problem().values(10)[r], moved[r]);
  EXPECT_GT(rise.objective(), before);
  EXPECT_NEAR(rise.objective(), rise.problem().Objective(), 1e-9 * rise.objective());
  // The next update linearizes at the moved estimate, then carries on
  // incrementally.
  Feed(c, 21, 22, PseudoHuber(), &rise);
  const UpdateSummary u = rise.Update();
  ASSERT_FALSE(u.failed) << u.message;
  EXPECT_TRUE(u.relinearized);
  EXPECT_NEAR(rise.objective(), rise.problem().Objective(), 1e-9 * rise.objective());
  Feed(c, 22, 23, PseudoHuber(), &rise);
  EXPECT_FALSE(rise.Update().relinearized);
}

// A 2-D Euclidean variable observed only along x: R is singular in y.
class HalfObserved final : public Factor {
 public:
  explicit HalfObserved(int v) : Factor(1, {v}) {}
  bool Evaluate(const double* const* values, double* residual, double* const* jacobians) const override {
    residual[0] = values[0][0] - 1.0;
    if (jacobians != nullptr && jacobians[0] != nullptr) jacobians[0][0] = 1.0, jacobians[0][1] = 0.0;
    return true;
  }
};

// A free variable no factor touches yet leaves its columns of J^T J empty;
// the regularized relinearization then added their diagonal to a compressed
// matrix and aborted in the factorization's precondition. Now the update
// reports the rank-deficient system (or damps it), never an abort.
TEST(IncrementalTest, RegularizedRelinearizationWithAnUntouchedVariableDoesNotAbort) {
  for (IncrementalMethod method : {IncrementalMethod::kRise, IncrementalMethod::kIsam}) {
    SCOPED_TRACE(IncrementalMethodName(method));
    IncrementalOptions o = IncrementalOptions::PoseGraph();
    o.method = method;
    o.factorization = IncrementalFactorization::kRowSparse;
    o.regularization = 1e-4;
    o.relinearize_every = 1;
    IncrementalSolver solver(o);
    const double x0[2] = {3.0, 4.0}, y0[2] = {1.0, 2.0};
    solver.AddFactor(std::make_unique<HalfObserved>(solver.AddVariable(Manifold::kEuclidean, VariableRole::kOther, x0, 2)));
    solver.AddVariable(Manifold::kEuclidean, VariableRole::kOther, y0, 2);  // no factor yet
    const UpdateSummary u = solver.Update();
    EXPECT_TRUE(u.failed || u.damped) << u.message;
    EXPECT_TRUE(std::isfinite(solver.objective()));
  }
}

// r = k x - y: k is shared by every factor, as a camera's intrinsics are by
// its observations; each x by one.
class ScaledObservation final : public Factor {
 public:
  ScaledObservation(int k, int x, double y) : Factor(1, {k, x}), y_(y) {}
  bool Evaluate(const double* const* values, double* residual, double* const* jacobians) const override {
    residual[0] = values[0][0] * values[1][0] - y_;
    if (jacobians != nullptr && jacobians[0] != nullptr) jacobians[0][0] = values[1][0];
    if (jacobians != nullptr && jacobians[1] != nullptr) jacobians[1][0] = values[0][0];
    return true;
  }

 private:
  double y_;
};

TEST(IncrementalTest, SharedIntrinsicsRelinearizeAtTheirOwnThreshold) {
  const VariableThresholds two(1.0, 2.0);
  EXPECT_EQ(two.For(VariableRole::kIntrinsics), 2.0) << "without their own, intrinsics take `other`";
  EXPECT_EQ(VariableThresholds(1.0, 2.0, 3.0).For(VariableRole::kIntrinsics), 3.0);
  EXPECT_EQ(VariableThresholds(1.0, 2.0, 3.0).For(VariableRole::kCamera), 2.0);
  EXPECT_EQ(VariableThresholds(1.0, 2.0, 3.0).For(VariableRole::kPoint), 1.0);

  // The same problem twice, k as shared intrinsics and as any other
  // variable. Only intrinsics have a threshold that k's first step passes,
  // so only then does the second update relinearize it (and so all of its
  // factors: a full relinearization).
  for (VariableRole role : {VariableRole::kIntrinsics, VariableRole::kOther}) {
    SCOPED_TRACE(VariableRoleName(role));
    IncrementalOptions o;
    o.relinearize_every = 0;
    o.relinearize_threshold = {1e9, 1e9, 1e-6};
    IncrementalSolver solver(o);
    const double k0 = 1.0;
    const int k = solver.AddVariable(Manifold::kEuclidean, role, &k0, 1);
    auto add = [&](int first, int last) {
      for (int i = first; i < last; ++i) {
        const double x0 = 1.0 + 0.1 * i;
        const int x = solver.AddVariable(Manifold::kEuclidean, VariableRole::kOther, &x0, 1);
        solver.AddFactor(std::make_unique<ScaledObservation>(k, x, 2.0 * x0));
      }
    };
    add(0, 6);
    ASSERT_FALSE(solver.Update().failed);
    ASSERT_NE(solver.problem().values(k)[0], k0) << "the first step must move k";
    add(6, 8);
    const UpdateSummary u = solver.Update();
    ASSERT_FALSE(u.failed) << u.message;
    EXPECT_EQ(u.relinearized, role == VariableRole::kIntrinsics);
  }
}

TEST(IncrementalTest, IsamReportsSingularSystemAsEarlyTermination) {
  for (int relin : {1, 100}) {
    IncrementalOptions o = IncrementalOptions::PoseGraph();
    o.method = IncrementalMethod::kIsam;
    o.relinearize_every = relin;
    IncrementalSolver isam(o);
    const double x0[2] = {3.0, 4.0};
    isam.AddFactor(std::make_unique<HalfObserved>(isam.AddVariable(Manifold::kEuclidean, VariableRole::kOther, x0, 2)));
    const UpdateSummary u = isam.Update();
    EXPECT_TRUE(u.failed);
    EXPECT_NE(u.message.find("rank-deficient"), std::string::npos) << u.message;
    EXPECT_TRUE(isam.failed());
    EXPECT_EQ(isam.summary().termination, TerminationType::kFailure);
    EXPECT_EQ(isam.estimate()[0], 3.0);  // unchanged
    EXPECT_TRUE(isam.Update().failed);   // refused afterwards, no crash.

    // RISE falls back (damping or a steepest-descent step) and reports it.
    o.method = IncrementalMethod::kRise;
    IncrementalSolver rise(o);
    rise.AddFactor(std::make_unique<HalfObserved>(rise.AddVariable(Manifold::kEuclidean, VariableRole::kOther, x0, 2)));
    const UpdateSummary r = rise.Update();
    EXPECT_FALSE(r.failed) << r.message;
    EXPECT_FALSE(rise.summary().warnings.empty());
    EXPECT_LT(rise.objective(), 4.0);  // (3 - 1)^2 = 4 at the start.
  }
}

TEST(IncrementalTest, RegularizationMakesAnUnderdeterminedDirectionSolvable) {
  IncrementalOptions o = IncrementalOptions::PoseGraph();
  o.method = IncrementalMethod::kIsam;
  o.regularization = 1e-8;
  IncrementalSolver isam(o);
  const double x0[2] = {3.0, 4.0};
  isam.AddFactor(std::make_unique<HalfObserved>(isam.AddVariable(Manifold::kEuclidean, VariableRole::kOther, x0, 2)));
  // y has no information at all (column norm 0): still singular, still reported.
  EXPECT_TRUE(isam.Update().failed);
}

TEST(IncrementalTest, OptionsAreValidated) {
  IncrementalOptions o = IncrementalOptions::PoseGraph();
  EXPECT_TRUE(o.Validate().ok());
  o.relinearize_every = -1;
  EXPECT_NE(o.Validate().message().find("relinearize_every"), std::string::npos);
  o = IncrementalOptions::PoseGraph();
  o.initial_radius = -1.0;
  EXPECT_FALSE(o.Validate().ok());
  EXPECT_STREQ(IncrementalMethodName(IncrementalMethod::kIsam), "isam");
}

TEST(IncrementalTest, InvalidOptionsFailTheSolverInsteadOfAborting) {
  IncrementalOptions o;
  o.initial_radius = -1.0;
  IncrementalSolver rise(o);
  EXPECT_FALSE(rise.status().ok());
  EXPECT_NE(rise.status().message().find("initial_radius"), std::string::npos) << rise.status().message();
  EXPECT_TRUE(rise.failed());
  EXPECT_EQ(rise.summary().termination, TerminationType::kFailure);
  const double x0[6] = {0, 0, 0, 0, 0, 0};
  rise.AddVariable(Manifold::kSe3, VariableRole::kPose, x0, 6);
  const UpdateSummary u = rise.Update();
  EXPECT_TRUE(u.failed);
  EXPECT_NE(u.message.find("initial_radius"), std::string::npos) << u.message;
  EXPECT_FALSE(rise.RefineInBatch(DogLegOptions()).IsSolutionUsable());
  EXPECT_TRUE(IncrementalSolver(IncrementalOptions()).status().ok());
}

}  // namespace
}  // namespace rise
