// SPDX-License-Identifier: BSD-3-Clause
// After every update of a replayed problem, the incremental solver's linear
// model must be the batch one at its linearization point (GTSAM's
// isam_check): R^T R = J^T J + D, -R^T d = J^T r = g, and the step it took
// is the batch dog-leg step (or GN step) for the same Delta and metric.
// Checked through the internal inspector on a camera-by-camera BA feed (the
// Schur-structured factor, with fluid relinearization, wildfire and moved
// points) and on a pose chain (the row-sparse factor, and the Schur one with
// an all-root problem).
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <random>
#include <map>
#include <set>
#include <utility>

#include <Eigen/Dense>
#include <gtest/gtest.h>

#include "rise/core/camera.h"
#include "rise/core/se3.h"
#include "rise/core/so3.h"
#include "rise/io/bal.h"
#include "rise/linear/square_root_factor.h"
#include "rise/model/bal_reprojection_factor.h"
#include "rise/model/se3_factors.h"
#include "rise/solve/batch_solvers.h"
#include "rise/solve/incremental.h"
#include "rise/solve/trust_region.h"

#include "solve/incremental_inspector.h"

namespace rise {
namespace {

// Tolerances. Entries of J^T J are compared against sqrt(H_ii H_jj), the
// gradient against sqrt(H_ii) |r|: scale-free, so BA's mix of radians,
// pixels of focal length and k2 needs no per-block constants. R is built by
// eliminations and updates by difference whose rounding is ~1e-16 per
// operation; 1e-9 leaves room for a few hundred updates. The step solves a
// system regularized by 1e-4 diag (condition ~1e8 at worst): 1e-6 relative.
constexpr double kHessianTol = 1e-9;
constexpr double kGradientTol = 1e-9;
constexpr double kStepTol = 1e-6;

struct Worst {
  double hessian = 0.0, gradient = 0.0, rhs = 0.0, step = 0.0;
  int checks = 0;
  // Partial back-substitutions checked against their bound, the worst
  // residual / bound, and how many took pushed changes into unrotated rows.
  int partial = 0, pushed = 0;
  int local = 0;  // local steps checked (CheckLocalStep).
  double partial_residual = 0.0;
};

// J and r of every factor the solver has taken in, at its linearization
// point, in the solver's column order.
void BatchLinearization(const IncrementalSolver& solver, int num_factors, Eigen::MatrixXd* J, Eigen::VectorXd* r) {
  internal::IncrementalInspector in(solver);
  const Problem& problem = solver.problem();
  const std::vector<double>& x = in.linearization_point();
  int rows = 0;
  for (int f = 0; f < num_factors; ++f) rows += problem.factor(f).residual_dim();
  const int n = in.factor().size();
  *J = Eigen::MatrixXd::Zero(rows, n);
  *r = Eigen::VectorXd::Zero(rows);
  int row = 0;
  for (int f = 0; f < num_factors; ++f) {
    const Factor& factor = problem.factor(f);
    const int k = factor.residual_dim();
    std::vector<std::vector<double>> blocks(factor.variables().size());
    std::vector<double*> ptrs(factor.variables().size(), nullptr);
    for (size_t s = 0; s < blocks.size(); ++s) {
      blocks[s].resize(static_cast<size_t>(k) * problem.dim(factor.variables()[s]));
      ptrs[s] = blocks[s].data();
    }
    std::vector<double> res(k);
    ASSERT_TRUE(problem.Linearize(f, res.data(), ptrs.data(), x.data(), solver.options().robustification));
    for (size_t s = 0; s < blocks.size(); ++s) {
      const int v = factor.variables()[s];
      const int col = in.column(v);
      if (col < 0) continue;
      const int dim = problem.dim(v);
      for (int i = 0; i < k; ++i) {
        for (int c = 0; c < dim; ++c) (*J)(row + i, col + c) += blocks[s][i * dim + c];
      }
    }
    for (int i = 0; i < k; ++i) (*r)[row + i] = res[i];
    row += k;
  }
}

// A local step (IncrementalOptions::local_cameras) is the dog-leg on the
// model of its variables alone, the others held where the step started:
// min |e - R_L s|^2, e = d - R delta0, over the local columns L. Checked
// against that model built densely from R, with the same metric and Delta;
// every point seen by a freed camera must be free too.
void CheckLocalStep(const IncrementalSolver& solver,
                    const Eigen::MatrixXd& Rd,
                    const Eigen::VectorXd& d,
                    const Eigen::VectorXd& scale,
                    Worst* worst) {
  internal::IncrementalInspector in(solver);
  const Problem& problem = solver.problem();
  std::set<int> free(in.last_local_roots().begin(), in.last_local_roots().end());
  free.insert(in.last_local_points().begin(), in.last_local_points().end());
  for (int c : in.last_local_roots()) {
    for (int f : problem.factors_of(c)) {
      for (int v : problem.factor(f).variables()) {
        if (problem.role(v) == VariableRole::kPoint && in.column(v) >= 0) {
          EXPECT_EQ(free.count(v), 1u) << "point " << v << " is seen by freed camera " << c << " but held";
        }
      }
    }
  }
  std::vector<int> cols;
  for (int v : free) {
    for (int i = 0; i < problem.dim(v); ++i) cols.push_back(in.column(v) + i);
  }
  const int k = static_cast<int>(cols.size());
  Eigen::MatrixXd RL(Rd.rows(), k);
  Eigen::VectorXd sl(k);
  for (int j = 0; j < k; ++j) RL.col(j) = Rd.col(cols[j]), sl[j] = scale[cols[j]];
  const Eigen::VectorXd origin = in.last_step_origin();
  const Eigen::VectorXd e = d - Rd * origin;
  const Eigen::MatrixXd HL = RL.transpose() * RL;
  const Eigen::VectorXd b = RL.transpose() * e;
  const Eigen::VectorXd gn = HL.llt().solve(b);
  Eigen::VectorXd step = gn;
  if (solver.options().method == IncrementalMethod::kRise) {
    const Eigen::VectorXd q = sl.cwiseProduct(sl).cwiseProduct(b);
    const double alpha = SteepestDescentScale(sl.cwiseProduct(b).squaredNorm(), q.dot(HL * q));
    const DogLegStep dl = ComputeDogLegStep(gn.cwiseQuotient(sl), alpha * sl.cwiseProduct(b), in.last_radius());
    step = sl.cwiseProduct(dl.h);
  }
  Eigen::VectorXd got(k), got_gn(k);
  for (int j = 0; j < k; ++j) {
    got[j] = in.last_step()[cols[j]] - origin[cols[j]];
    got_gn[j] = in.last_gauss_newton_step()[cols[j]] - origin[cols[j]];
  }
  // The model reduction of the step taken (wildfire may hold some back).
  Eigen::VectorXd taken(k);
  for (int j = 0; j < k; ++j) taken[j] = in.last_step_taken()[cols[j]] - origin[cols[j]];
  const double predicted = 2.0 * b.dot(taken) - (RL * taken).squaredNorm();
  EXPECT_NEAR(in.last_predicted_reduction(), predicted, kStepTol * std::max(std::abs(predicted), e.squaredNorm() * 1e-6))
      << "the local step's model reduction";
  const double egn = (got_gn - gn).norm() / std::max(gn.norm(), 1e-300);
  const double es = (got - step).norm() / std::max(step.norm(), 1e-300);
  EXPECT_LE(egn, kStepTol) << "the local Gauss-Newton step vs the dense conditional one";
  EXPECT_LE(es, kStepTol) << "the local step vs the dense conditional dog-leg at Delta = " << in.last_radius();
  worst->step = std::max({worst->step, es, egn});
  ++worst->local;
  ++worst->checks;
}

void CheckInvariants(const IncrementalSolver& solver, Worst* worst) {
  SCOPED_TRACE("after update " + std::to_string(solver.updates().size()));
  internal::IncrementalInspector in(solver);
  const SquareRootInformation& R = in.factor();
  const int n = R.size();
  Eigen::MatrixXd J;
  Eigen::VectorXd r;
  BatchLinearization(solver, solver.problem().num_factors(), &J, &r);
  Eigen::MatrixXd H = J.transpose() * J;
  const Eigen::VectorXd D = in.Damping();
  ASSERT_EQ(D.size(), n) << "the factor must tell its regularization";
  H.diagonal() += D;
  const Eigen::VectorXd g = J.transpose() * r;

  const Eigen::MatrixXd Rd = R.ToDense();
  ASSERT_EQ(Rd.cols(), n);
  const Eigen::MatrixXd RtR = Rd.transpose() * Rd;
  const Eigen::VectorXd Rtd = Rd.transpose() * R.d();
  const double r_norm = std::max(r.norm(), 1e-300);
  double eh = 0.0, eg = 0.0, ed = 0.0;
  for (int i = 0; i < n; ++i) {
    ASSERT_GT(H(i, i), 0.0) << "column " << i;
    for (int j = 0; j < n; ++j) eh = std::max(eh, std::abs(RtR(i, j) - H(i, j)) / std::sqrt(H(i, i) * H(j, j)));
    eg = std::max(eg, std::abs(in.gradient()[i] - g[i]) / (std::sqrt(H(i, i)) * r_norm));
    ed = std::max(ed, std::abs(-Rtd[i] - g[i]) / (std::sqrt(H(i, i)) * r_norm));
  }
  EXPECT_LE(eh, kHessianTol) << "R^T R vs J^T J + D";
  EXPECT_LE(eg, kGradientTol) << "the cached g vs J^T r";
  EXPECT_LE(ed, kGradientTol) << "-R^T d vs J^T r";

  // The step of the same Delta in the same metric, from the batch system.
  Eigen::VectorXd s = Eigen::VectorXd::Ones(n);
  if (solver.options().jacobian_scaling) s = (1.0 / (1.0 + H.diagonal().array().sqrt())).matrix();
  ASSERT_EQ(in.last_scale().size(), n);
  EXPECT_LE((in.last_scale() - s).cwiseQuotient(s).cwiseAbs().maxCoeff(), 1e-6);
  if (!in.last_local_roots().empty()) {
    CheckLocalStep(solver, Rd, R.d(), s, worst);
    return;
  }
  Eigen::VectorXd h_gn = H.llt().solve(-g);
  // A partial back-substitution (kRowSparse, a threshold above 0) solves
  // R h = d only to its tolerance: each row's residual is at most
  // 2 sum_j |R_ij| tol_j (SquareRootFactor::SolveChanged). The dog-leg built
  // on that h_gn is then checked as tightly as an exact one.
  const Eigen::VectorXd& tolerance = in.last_back_substitution_tolerance();
  if (tolerance.size() == n && n > 0 && tolerance.maxCoeff() > 0.0) {
    const Eigen::VectorXd& partial = in.last_gauss_newton_step();
    ASSERT_EQ(partial.size(), n);
    const Eigen::VectorXd residual = Rd * partial - R.d();
    const Eigen::MatrixXd above = Rd.cwiseAbs().triangularView<Eigen::StrictlyUpper>();
    const Eigen::VectorXd bound = 2.0 * above * tolerance;
    const Eigen::VectorXd magnitude = R.d().cwiseAbs() + Rd.cwiseAbs() * partial.cwiseAbs();
    for (int i = 0; i < n; ++i) {
      EXPECT_LE(std::abs(residual[i]), bound[i] + 1e-10 * magnitude[i]) << "R h_gn - d, row " << i;
      if (bound[i] > 0.0) worst->partial_residual = std::max(worst->partial_residual, std::abs(residual[i]) / bound[i]);
    }
    h_gn = partial;
    ++worst->partial;
    const auto* row_sparse = dynamic_cast<const SquareRootFactor*>(&R);
    if (row_sparse != nullptr && row_sparse->last_rows_pushed() > 0) ++worst->pushed;
  }
  Eigen::VectorXd h = h_gn;
  if (solver.options().method == IncrementalMethod::kRise) {
    const Eigen::VectorXd q = s.cwiseProduct(s).cwiseProduct(g);
    const double alpha = SteepestDescentScale(s.cwiseProduct(g).squaredNorm(), q.dot(H * q));
    const DogLegStep step = ComputeDogLegStep(h_gn.cwiseQuotient(s), -alpha * s.cwiseProduct(g), in.last_radius());
    h = s.cwiseProduct(step.h);
  }
  const double es = (in.last_step() - h).norm() / std::max(h.norm(), 1e-300);
  EXPECT_LE(es, kStepTol) << "the step vs the batch dog-leg step at Delta = " << in.last_radius();
  worst->hessian = std::max(worst->hessian, eh);
  worst->gradient = std::max(worst->gradient, eg);
  worst->rhs = std::max(worst->rhs, ed);
  worst->step = std::max(worst->step, es);
  ++worst->checks;
}

// Camera-by-camera BA, as the online feed does it: a point enters with its
// second camera; every observation between entered cameras and points is a factor.
class BaReplay {
 public:
  // skip: (camera, point) observations never added.
  // constant_cameras: the first ones are held (a fixed gauge).
  BaReplay(const BalProblem& bal,
           IncrementalSolver* solver,
           std::set<std::pair<int, int>> skip = {},
           int constant_cameras = 0)
      : bal_(bal), solver_(solver), skip_(std::move(skip)), constant_cameras_(constant_cameras) {
    camera_id_.assign(bal_.num_cameras(), -1);
    point_id_.assign(bal_.num_points(), -1);
    seen_.assign(bal_.num_points(), 0);
  }
  void AddCamera(int c) {
    camera_id_[c] = solver_->AddVariable(Manifold::kBalCamera, VariableRole::kCamera, bal_.camera(c), 9);
    if (c < constant_cameras_) solver_->SetConstant(camera_id_[c], true);
    for (const BalObservation& ob : bal_.observations) {
      if (ob.camera == c) ++seen_[ob.point];
    }
    for (int p = 0; p < bal_.num_points(); ++p) {
      if (point_id_[p] < 0 && seen_[p] >= 2) {
        point_id_[p] = solver_->AddVariable(Manifold::kEuclidean, VariableRole::kPoint, bal_.point(p), 3);
        for (const BalObservation& ob : bal_.observations) {
          if (ob.point == p && camera_id_[ob.camera] >= 0) AddObservation(ob);
        }
      } else if (point_id_[p] >= 0) {
        for (const BalObservation& ob : bal_.observations) {
          if (ob.point == p && ob.camera == c) AddObservation(ob);
        }
      }
    }
  }
  int point_id(int p) const { return point_id_[p]; }
  int camera_id(int c) const { return camera_id_[c]; }
  // The factor of observation (camera, point), or -1.
  int factor_of(int camera, int point) const {
    const auto it = factor_of_.find({camera, point});
    return it == factor_of_.end() ? -1 : it->second;
  }

 private:
  void AddObservation(const BalObservation& ob) {
    if (skip_.count({ob.camera, ob.point}) > 0) return;
    factor_of_[{ob.camera, ob.point}] =
        solver_->AddFactor(std::make_unique<BalReprojectionFactor>(
                               camera_id_[ob.camera], point_id_[ob.point], Eigen::Vector2d(ob.x, ob.y), 1.0),
                           RobustKernel{LossType::kPseudoHuber, 1.0, KernelMode::kPerBlock});
  }
  const BalProblem& bal_;
  IncrementalSolver* solver_;
  std::set<std::pair<int, int>> skip_;
  int constant_cameras_ = 0;
  std::map<std::pair<int, int>, int> factor_of_;
  std::vector<int> camera_id_, point_id_, seen_;
};

IncrementalOptions BaOptions(IncrementalMethod method) {
  IncrementalOptions o = IncrementalOptions::PoseGraph();
  o.method = method;
  o.factorization = IncrementalFactorization::kSchur;
  o.relinearize_every = 0;
  o.robustification = Robustification::kSqrtCost;
  o.jacobian_scaling = true;
  o.initial_radius = 1e4;
  o.regularization = 1e-4;
  // Thresholds at which updates relinearize some variables (points more
  // often than cameras, so that others fold new rows) and hold others back:
  // every path of the factor runs (the counts are checked below).
  o.relinearize_threshold = {4.0, 50.0};
  o.wildfire_threshold = {0.5, 0.5};
  o.num_threads = 2;
  return o;
}

// Cameras along a strip (as a vehicle's), each seeing the points of a
// window ahead of it: a new camera touches some of the points, not all, so
// updates re-eliminate some blocks and refactor part of the root.
BalProblem Strip(int num_cameras, int num_points, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> normal;
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  BalProblem truth, bal;
  for (int k = 0; k < num_cameras; ++k) {
    const Eigen::Vector3d w(0.02 * normal(rng), 0.02 * normal(rng), 0.02 * normal(rng));
    const Eigen::Vector3d c(k, 0.1 * std::sin(k), 0.0);
    const Eigen::Vector3d t = -(AngleAxisToRotationMatrix(w) * c);
    const double cam[9] = {w.x(), w.y(), w.z(), t.x(), t.y(), t.z(), 1000.0, 0.0, 0.0};
    truth.cameras.insert(truth.cameras.end(), cam, cam + 9);
  }
  for (int p = 0; p < num_points; ++p) {
    const double X[3] = {
        -1.0 + (num_cameras + 1.0) * uniform(rng), -1.0 + 2.0 * uniform(rng), -6.0 + 2.0 * uniform(rng)};
    truth.points.insert(truth.points.end(), X, X + 3);
  }
  bal = truth;
  for (int p = 0; p < num_points; ++p) {
    for (int k = 0; k < num_cameras; ++k) {
      double uv[2];
      if (!ProjectBal(truth.camera(k), truth.point(p), uv, nullptr, nullptr)) continue;
      if (std::abs(uv[0]) > 320.0 || std::abs(uv[1]) > 240.0) continue;
      // An outlier now and then, so the robust kernel's weights matter.
      const double noise = uniform(rng) < 0.03 ? 20.0 : 0.5;
      bal.observations.push_back({k, p, uv[0] + noise * normal(rng), uv[1] + noise * normal(rng)});
    }
  }
  for (int k = 0; k < num_cameras; ++k) {
    for (int i = 0; i < 3; ++i) bal.camera(k)[i] += 0.001 * normal(rng), bal.camera(k)[3 + i] += 0.005 * normal(rng);
  }
  for (int p = 0; p < num_points; ++p) {
    for (int i = 0; i < 3; ++i) bal.point(p)[i] += 0.01 * normal(rng);
  }
  return bal;
}

TEST(IncrementalInvariantsTest, SchurFactorMatchesBatchAfterEveryBaUpdate) {
  for (IncrementalMethod method : {IncrementalMethod::kRise, IncrementalMethod::kIsam}) {
    SCOPED_TRACE(IncrementalMethodName(method));
    const BalProblem bal = Strip(14, 200, 11);
    IncrementalSolver solver(BaOptions(method));
    BaReplay feed(bal, &solver);
    Worst worst;
    int fluid = 0, held_back = 0, partial = 0, folded = 0;
    feed.AddCamera(0);
    for (int c = 1; c < bal.num_cameras(); ++c) {
      feed.AddCamera(c);
      const UpdateSummary u = solver.Update();
      ASSERT_FALSE(u.failed) << u.message;
      ASSERT_EQ(solver.factorization(), IncrementalFactorization::kSchur);
      if (std::getenv("RISE_TEST_VERBOSE") != nullptr) {
        std::printf(
            "update %d: relin %d vars %d factors %d points %d (%d folded) root %d/%d moved %d eval %d acc %d rho %.3g "
            "%s\n",
            u.update,
            u.relinearized,
            u.variables_relinearized,
            u.factors_linearized,
            u.points_eliminated,
            u.points_folded,
            u.root_refactored,
            9 * c,
            u.variables_moved,
            u.factors_evaluated,
            u.accepted,
            u.rho,
            StepKindName(u.step_kind));
      }
      CheckInvariants(solver, &worst);
      if (HasFailure()) return;
      fluid += u.variables_relinearized > 0 && !u.relinearized ? 1 : 0;
      held_back += u.variables_moved < solver.problem().num_variables() ? 1 : 0;
      folded += u.points_folded;
      partial += u.points_eliminated > 0 && u.points_eliminated < solver.problem().num_variables() - c - 1 &&
                         u.root_refactored < 9 * c
                     ? 1
                     : 0;
    }
    // More updates with no new data: fluid relinearization converges on its own.
    for (int i = 0; i < 5; ++i) {
      const UpdateSummary u = solver.Update();
      ASSERT_FALSE(u.failed) << u.message;
      CheckInvariants(solver, &worst);
      fluid += u.variables_relinearized > 0 && !u.relinearized ? 1 : 0;
    }
    std::printf(
        "%s: %d checks, worst R^T R %.2e, g %.2e, R^T d %.2e, step %.2e; %d fluid updates, %d held back, "
        "%d partial, %d points folded\n",
        IncrementalMethodName(method),
        worst.checks,
        worst.hessian,
        worst.gradient,
        worst.rhs,
        worst.step,
        fluid,
        held_back,
        partial,
        folded);
    EXPECT_GT(fluid, 0) << "no update relinearized a subset: the test does not cover fluid relinearization";
    EXPECT_GT(partial, 0) << "no update re-eliminated only some points and refactored only part of the root";
    EXPECT_GT(held_back, 0) << "no proposal held a variable back";
    EXPECT_GT(folded, 0) << "no point took new rows by Givens rotations";
  }
}

// Local steps (IncrementalOptions::local_cameras): after every update the
// model is still the batch one, a local step is the dense conditional
// dog-leg of its variables (CheckLocalStep), and every other variable keeps
// its estimate bit for bit; periodic full relinearizations step globally.
TEST(IncrementalInvariantsTest, LocalStepsAreTheConditionalDogLegOfTheirVariables) {
  for (IncrementalMethod method : {IncrementalMethod::kRise, IncrementalMethod::kIsam}) {
    SCOPED_TRACE(IncrementalMethodName(method));
    const BalProblem bal = Strip(20, 300, 21);
    IncrementalOptions o = BaOptions(method);
    o.local_cameras = 2;
    o.relinearize_every = 10;
    o.global_step_every = 3;
    IncrementalSolver solver(o);
    BaReplay feed(bal, &solver);
    Worst worst;
    int local = 0, global = 0, from_estimate = 0;
    feed.AddCamera(0);
    for (int c = 1; c < bal.num_cameras(); ++c) {
      feed.AddCamera(c);
      const std::vector<double> before = solver.problem().parameters();
      const int known = static_cast<int>(solver.updates().empty() ? 0 : before.size());
      const UpdateSummary u = solver.Update();
      ASSERT_FALSE(u.failed) << u.message;
      CheckInvariants(solver, &worst);
      if (HasFailure()) return;
      internal::IncrementalInspector in(solver);
      if (std::getenv("RISE_TEST_VERBOSE") != nullptr) {
        std::printf("update %d: local %d (%d variables) relinearized %d free %zu accepted %d rho %.3g\n", u.update,
                    u.local_step, u.local_variables, u.relinearized, in.last_local_roots().size(), u.accepted, u.rho);
      }
      if (!u.local_step) {
        // A full relinearization steps from x_lin = the estimate, and so do
        // global steps before any local one; after one, a global step is
        // from the estimate, on every variable.
        ++global;
        from_estimate += in.last_local_roots().empty() ? 0 : 1;
        if (u.relinearized) {
          EXPECT_TRUE(in.last_local_roots().empty());
        }
        continue;
      }
      ++local;
      EXPECT_FALSE(u.relinearized);
      EXPECT_EQ(static_cast<int>(in.last_local_roots().size() + in.last_local_points().size()), u.local_variables);
      std::set<int> free(in.last_local_roots().begin(), in.last_local_roots().end());
      free.insert(in.last_local_points().begin(), in.last_local_points().end());
      const Problem& problem = solver.problem();
      int held = 0;
      for (int v = 0; v < problem.num_variables(); ++v) {
        const int off = problem.parameter_offset(v);
        if (free.count(v) > 0 || off + problem.dim(v) > known) continue;
        for (int i = 0; i < problem.dim(v); ++i) EXPECT_EQ(problem.values(v)[i], before[off + i]) << "variable " << v;
        ++held;
      }
      EXPECT_GT(held, 0) << "a local step that holds nothing";
    }
    std::printf("%s: %d local steps, %d global (%d from the estimate); worst step %.2e, R^T R %.2e\n",
                IncrementalMethodName(method), local, global, from_estimate, worst.step, worst.hessian);
    EXPECT_GT(local, 5);
    EXPECT_GT(from_estimate, 1);
    EXPECT_GT(global - from_estimate, 1);
    EXPECT_EQ(worst.local, local + from_estimate);
  }
}

TEST(IncrementalInvariantsTest, MovedPointsAreRelinearizedAlone) {
  const BalProblem bal = Strip(8, 120, 12);
  IncrementalOptions o = BaOptions(IncrementalMethod::kRise);
  o.relinearize_threshold = {1e9, 1e9};  // only SetValues relinearizes.
  IncrementalSolver solver(o);
  BaReplay feed(bal, &solver);
  feed.AddCamera(0);
  feed.AddCamera(1);
  ASSERT_FALSE(solver.Update().failed);
  feed.AddCamera(2);
  ASSERT_FALSE(solver.Update().failed);
  Worst worst;
  // Move two points as re-triangulation would.
  int moved = 0;
  for (int p = 0; p < bal.num_points() && moved < 2; ++p) {
    const int v = feed.point_id(p);
    if (v < 0) continue;
    Eigen::Vector3d X = Eigen::Map<const Eigen::Vector3d>(solver.problem().values(v));
    X += Eigen::Vector3d(0.01, -0.02, 0.015);
    solver.SetValues(v, X.data());
    EXPECT_EQ(solver.last_moved(v), static_cast<int>(solver.updates().size()));
    ++moved;
  }
  EXPECT_NEAR(solver.objective(), solver.problem().Objective(), 1e-9 * solver.objective());
  feed.AddCamera(3);
  const UpdateSummary u = solver.Update();
  ASSERT_FALSE(u.failed) << u.message;
  EXPECT_FALSE(u.relinearized);
  EXPECT_EQ(u.variables_relinearized, 2);
  CheckInvariants(solver, &worst);
  EXPECT_NEAR(solver.objective(), solver.problem().Objective(), 1e-9 * solver.objective());
}

// Removing a factor equals never adding it (ISAM2's removeFactorIndices).
// After every update the model is the batch one of the factors left (the
// batch linearization reads removed factors as zero rows): also for a point
// that lost every observation (held by a unit block, which Damping()
// reports) and for a factor removed while staged. The estimate then ends
// where a solver that never had those observations ends.
TEST(IncrementalInvariantsTest, RemovingFactorsEqualsNeverAddingThem) {
  for (IncrementalMethod method : {IncrementalMethod::kRise, IncrementalMethod::kIsam}) {
    SCOPED_TRACE(IncrementalMethodName(method));
    const BalProblem bal = Strip(10, 120, 13);
    constexpr int kRemoveAfter = 5;  // incorporated removals after this camera's update.
    // Observations per point among cameras 0..kRemoveAfter.
    std::vector<int> early(bal.num_points(), 0);
    for (const BalObservation& ob : bal.observations) early[ob.point] += ob.camera <= kRemoveAfter ? 1 : 0;
    std::set<std::pair<int, int>> gone;
    int emptied = -1, thinned = 0;
    for (int p = 0; p < bal.num_points(); ++p) {
      if (emptied < 0 && early[p] >= 3) {
        emptied = p;  // every observation of it, present and future.
        for (const BalObservation& ob : bal.observations) {
          if (ob.point == p) gone.insert({ob.camera, p});
        }
      } else if (p != emptied && early[p] >= 4 && thinned < 3) {
        for (const BalObservation& ob : bal.observations) {
          if (ob.point == p && ob.camera <= kRemoveAfter) {
            gone.insert({ob.camera, p});  // one early observation.
            ++thinned;
            break;
          }
        }
      }
    }
    ASSERT_GE(emptied, 0);
    ASSERT_EQ(thinned, 3);
    // One observation of camera kRemoveAfter + 1 removed while staged.
    int staged_point = -1;
    for (const BalObservation& ob : bal.observations) {
      if (ob.camera == kRemoveAfter + 1 && early[ob.point] >= 2 && gone.count({ob.camera, ob.point}) == 0) {
        staged_point = ob.point;
        gone.insert({ob.camera, ob.point});
        break;
      }
    }
    ASSERT_GE(staged_point, 0);

    IncrementalSolver a(BaOptions(method)), b(BaOptions(method));
    // Two cameras held: without a fixed gauge the two runs could end at the
    // same optimum in different similarity frames.
    BaReplay feed_a(bal, &a, {}, 2), feed_b(bal, &b, gone, 2);
    Worst worst;
    feed_a.AddCamera(0);
    feed_b.AddCamera(0);
    int removed = 0;
    int incorporated = 0;  // factors of a that entered an update.
    auto remove_gone = [&](int through_camera) {
      for (const auto& [camera, point] : gone) {
        const int f = feed_a.factor_of(camera, point);
        if (camera > through_camera || f < 0 || a.problem().IsRemoved(f)) continue;
        const double before = a.objective();
        const double own = f < incorporated ? a.factor_objective(f) : 0.0;
        ASSERT_TRUE(a.RemoveFactor(f).ok());
        EXPECT_NEAR(a.objective(), before - own, 1e-9 * std::max(1.0, before));
        ++removed;
      }
    };
    for (int c = 1; c < bal.num_cameras(); ++c) {
      feed_a.AddCamera(c);
      feed_b.AddCamera(c);
      // The staged one, and later observations of the emptied point as they come.
      if (c > kRemoveAfter) remove_gone(c);
      const UpdateSummary ua = a.Update();
      ASSERT_FALSE(ua.failed) << ua.message;
      EXPECT_FALSE(ua.damped) << ua.message;
      incorporated = a.problem().num_factors();
      ASSERT_FALSE(b.Update().failed);
      CheckInvariants(a, &worst);
      if (HasFailure()) return;
      if (c == kRemoveAfter) remove_gone(c);  // incorporated: they were in R.
    }
    EXPECT_EQ(removed, static_cast<int>(gone.size()));
    EXPECT_TRUE(a.problem().factors_of(feed_a.point_id(emptied)).empty());
    EXPECT_FALSE(a.RemoveFactor(feed_a.factor_of(0, emptied)).ok()) << "removed twice";
    EXPECT_FALSE(a.RemoveFactor(a.problem().num_factors()).ok()) << "no such factor";
    EXPECT_NEAR(a.objective(), a.problem().Objective(), 1e-9 * a.objective());
    std::printf("%s removal: %d checks, worst R^T R %.2e, g %.2e, step %.2e\n", IncrementalMethodName(method),
                worst.checks, worst.hessian, worst.gradient, worst.step);
    // The batch comparison below is the same for both methods (it starts
    // from each one's estimate, but is method-free): RISE's run alone.
    if (method != IncrementalMethod::kRise) continue;
    // Both far into batch dog-leg from where they are (RISE's own
    // relinearizations stall on rejected steps here, in both runs). The
    // pseudo-Huber tail converges linearly (rho -> 2: the IRLS model
    // predicts half of each decrease), so the runs stop on the iteration
    // limit, each decrease by then a millionth of the cost or less.
    DogLegOptions polish;
    polish.settings.stop.function_tolerance = 1e-9;
    polish.settings.stop.max_iterations = 500;
    const Summary pa = a.RefineInBatch(polish), pb = b.RefineInBatch(polish);
    for (const Summary* p : {&pa, &pb}) {
      ASSERT_TRUE(p->IsSolutionUsable()) << p->BriefReport();
      ASSERT_FALSE(p->records.empty());
      EXPECT_LE(p->records.back().cost_change, 1e-6 * p->final_cost) << p->BriefReport();
    }
    ASSERT_FALSE(a.Relinearize().failed);  // the model after a batch refinement, removed factors included.
    CheckInvariants(a, &worst);
    const double sa = a.objective(), sb = b.objective();
    std::printf("after batch dog-leg: S %.10g removed vs %.10g never added\n", sa, sb);
    EXPECT_NEAR(sa, sb, 1e-7 * sb);
    double worst_camera = 0.0;
    for (int c = 0; c < bal.num_cameras(); ++c) {
      const Eigen::Map<const Eigen::Matrix<double, 9, 1>> ca(a.problem().values(feed_a.camera_id(c)));
      const Eigen::Map<const Eigen::Matrix<double, 9, 1>> cb(b.problem().values(feed_b.camera_id(c)));
      worst_camera = std::max(worst_camera, (ca - cb).norm() / cb.norm());
    }
    EXPECT_LE(worst_camera, 1e-5);
    // The emptied point is held: it contributes nothing and does not move.
    const int v = feed_a.point_id(emptied);
    const Eigen::Vector3d held = Eigen::Map<const Eigen::Vector3d>(a.problem().values(v));
    ASSERT_FALSE(a.Relinearize().failed);
    EXPECT_TRUE(held == Eigen::Map<const Eigen::Vector3d>(a.problem().values(v)));
  }
}

// A noisy 3-D pose chain with loop closures every `loop` poses (no points).
// closures: loop closures (by their newer pose) that are removed two updates
// after they arrive, or never added when never_add.
void FeedChain(int n,
               int loop,
               unsigned seed,
               IncrementalSolver* solver,
               Worst* worst,
               const std::set<int>& closures = {},
               bool never_add = false) {
  std::map<int, int> closure_factor;  // pose -> its loop closure's factor.
  std::mt19937 rng(seed);
  std::normal_distribution<double> normal;
  Matrix6d sqrt_info = Matrix6d::Zero();
  sqrt_info.diagonal() << 25, 25, 25, 10, 10, 10;
  std::vector<Vector6d> truth(n);
  for (int k = 0; k < n; ++k) {
    const double a = 2.0 * M_PI * k / loop;
    truth[k] << 0.0, 0.0, a + M_PI / 2, 5.0 * std::cos(a), 5.0 * std::sin(a), 0.1 * k;
  }
  auto noisy = [&](const Vector6d& z) {
    Vector6d xi;
    for (int r = 0; r < 6; ++r) xi[r] = normal(rng) / sqrt_info(r, r);
    return Se3Compose(z, Se3Exp(xi));
  };
  for (int k = 0; k < n; ++k) {
    Vector6d init = truth[k];
    if (k > 0) {
      const Vector6d z = noisy(Se3Compose(Se3Inverse(truth[k - 1]), truth[k]));
      init = Se3Compose(Eigen::Map<const Vector6d>(solver->problem().values(k - 1)), z);
      solver->AddVariable(Manifold::kSe3, VariableRole::kPose, init.data(), 6);
      solver->AddFactor(std::make_unique<Se3BetweenFactor>(k - 1, k, z, sqrt_info));
      if (k >= loop) {
        const Vector6d z_loop = noisy(Se3Compose(Se3Inverse(truth[k - loop]), truth[k]));
        if (!(never_add && closures.count(k) > 0)) {
          closure_factor[k] = solver->AddFactor(std::make_unique<Se3BetweenFactor>(k - loop, k, z_loop, sqrt_info));
        }
      }
      if (!never_add && closures.count(k - 2) > 0) {
        const Status removed = solver->RemoveFactor(closure_factor.at(k - 2));
        ASSERT_TRUE(removed.ok()) << removed.message();
      }
    } else {
      solver->AddVariable(Manifold::kSe3, VariableRole::kPose, init.data(), 6);
      solver->SetConstant(0, true);
      continue;
    }
    const UpdateSummary u = solver->Update();
    ASSERT_FALSE(u.failed) << u.message;
    CheckInvariants(*solver, worst);
    if (::testing::Test::HasFailure()) return;
  }
}

TEST(IncrementalInvariantsTest, RowSparseFactorMatchesBatchAfterEveryPoseUpdate) {
  for (IncrementalMethod method : {IncrementalMethod::kRise, IncrementalMethod::kIsam}) {
    SCOPED_TRACE(IncrementalMethodName(method));
    IncrementalOptions o = IncrementalOptions::PoseGraph();
    o.method = method;
    o.relinearize_every = 5;
    IncrementalSolver solver(o);
    Worst worst;
    FeedChain(30, 8, 5, &solver, &worst);
    EXPECT_EQ(solver.factorization(), IncrementalFactorization::kRowSparse);
    std::printf("%s row-sparse: %d checks, worst R^T R %.2e, g %.2e, R^T d %.2e, step %.2e; "
                "%d partial back-substitutions (%d with pushes), worst residual %.2f of its bound\n",
                IncrementalMethodName(method),
                worst.checks,
                worst.hessian,
                worst.gradient,
                worst.rhs,
                worst.step,
                worst.partial,
                worst.pushed,
                worst.partial_residual);
    // The default threshold is partial, and unrotated rows take pushes.
    EXPECT_GT(worst.partial, 0);
    EXPECT_GT(worst.pushed, 0);
  }
}

// The row-sparse R cannot take rows out: a removal rebuilds it at the next
// update, and the model is that of a chain that never had those closures.
TEST(IncrementalInvariantsTest, RowSparseRemovalEqualsNeverAdding) {
  for (IncrementalMethod method : {IncrementalMethod::kRise, IncrementalMethod::kIsam}) {
    SCOPED_TRACE(IncrementalMethodName(method));
    IncrementalOptions o = IncrementalOptions::PoseGraph();
    o.method = method;
    o.relinearize_every = 5;
    // Exact back-substitution: a partial one leaves h_gn within its threshold
    // in the scaled metric, which is not CheckInvariants' 1e-6 of the step
    // (this chain's seed 7 gives 0.9% at update 21 without any removal).
    o.back_substitution_threshold = {0.0, 0.0};
    IncrementalSolver a(o), b(o);
    Worst worst, unused;
    const std::set<int> closures = {10, 17, 18};
    FeedChain(30, 8, 7, &a, &worst, closures);
    if (HasFailure()) return;
    FeedChain(30, 8, 7, &b, &unused, closures, /*never_add=*/true);
    if (HasFailure()) return;
    ASSERT_EQ(a.factorization(), IncrementalFactorization::kRowSparse);
    EXPECT_EQ(a.problem().num_removed_factors(), 3);
    EXPECT_EQ(a.problem().num_factors(), b.problem().num_factors() + 3);
    for (int i = 0; i < 5; ++i) {
      ASSERT_FALSE(a.Relinearize().failed);
      ASSERT_FALSE(b.Relinearize().failed);
    }
    CheckInvariants(a, &worst);
    std::printf("%s row-sparse removal: %d checks, worst R^T R %.2e, step %.2e; S %.12g vs %.12g never added\n",
                IncrementalMethodName(method), worst.checks, worst.hessian, worst.step, a.objective(), b.objective());
    EXPECT_NEAR(a.objective(), b.objective(), 1e-9 * b.objective());
    double worst_pose = 0.0;
    for (int k = 0; k < 30; ++k) {
      const Eigen::Map<const Vector6d> pa(a.problem().values(k)), pb(b.problem().values(k));
      worst_pose = std::max(worst_pose, (pa - pb).norm());
    }
    EXPECT_LE(worst_pose, 1e-7);
  }
}

TEST(IncrementalInvariantsTest, SchurFactorWithOnlyRootVariablesMatchesBatch) {
  IncrementalOptions o = IncrementalOptions::PoseGraph();
  o.factorization = IncrementalFactorization::kSchur;
  o.relinearize_every = 0;
  o.relinearize_threshold = {0.02, 0.02};
  o.wildfire_threshold = {1e-4, 1e-4};
  IncrementalSolver solver(o);
  Worst worst;
  FeedChain(30, 8, 6, &solver, &worst);
  EXPECT_EQ(solver.factorization(), IncrementalFactorization::kSchur);
  std::printf("schur, poses only: %d checks, worst R^T R %.2e, g %.2e, R^T d %.2e, step %.2e\n",
              worst.checks,
              worst.hessian,
              worst.gradient,
              worst.rhs,
              worst.step);
}

}  // namespace
}  // namespace rise
