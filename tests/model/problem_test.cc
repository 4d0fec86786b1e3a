// SPDX-License-Identifier: BSD-3-Clause
// Problem: dense ids, factors_of, names, constant variables and Linearize's
// Jacobian contract, Plus for each manifold (kSe3 against the 4x4 matrix
// exponential), Objective / Cost (kernels, undefined residuals, threads), and
// the numeric_jacobian checker itself (kSe3 factor, detection of a wrong
// Jacobian).
#include "rise/model/problem.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <random>
#include <string>
#include <unsupported/Eigen/MatrixFunctions>
#include <vector>

#include <Eigen/Core>
#include <gtest/gtest.h>

#include "rise/core/camera.h"
#include "rise/core/so3.h"
#include "rise/model/bal_reprojection_factor.h"

#include "testing/eigen_helpers.h"
#include "testing/numeric_jacobian.h"

namespace rise {
namespace {

using CameraJacobian = Eigen::Matrix<double, 2, 9, Eigen::RowMajor>;
using PointJacobian = Eigen::Matrix<double, 2, 3, Eigen::RowMajor>;

RobustKernel Kernel(LossType type, double scale, KernelMode mode = KernelMode::kPerBlock) {
  RobustKernel k;
  k.type = type;
  k.scale = scale;
  k.mode = mode;
  return k;
}

using testing::RandomUnit;

// A small synthetic BA problem: cameras on a circle looking at points near
// the origin, observations with noise of `noise_px` (and a few outliers).
struct Scene {
  Problem problem;
  std::vector<int> cameras, points;
};

Scene MakeScene(int num_cameras, int num_points, double noise_px, unsigned seed, const RobustKernel& kernel) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  Scene scene;
  std::vector<BalCamera> cams;
  for (int i = 0; i < num_cameras; ++i) {
    BalCamera c;
    // Camera i looks down -z from (0, 0, 10) after a small random rotation.
    c << 0.05 * normal(rng), 0.05 * normal(rng), 0.05 * normal(rng), 0.3 * normal(rng), 0.3 * normal(rng),
        -10.0 + 0.3 * normal(rng), 800.0 + 50.0 * normal(rng), -0.05, 0.01;
    cams.push_back(c);
    scene.cameras.push_back(
        scene.problem.AddVariable(Manifold::kBalCamera, VariableRole::kCamera, c.data(), kBalCameraDim));
  }
  std::vector<Eigen::Vector3d> pts;
  for (int j = 0; j < num_points; ++j) {
    const Eigen::Vector3d X(2.0 * normal(rng), 2.0 * normal(rng), normal(rng));
    pts.push_back(X);
    scene.points.push_back(scene.problem.AddVariable(Manifold::kEuclidean, VariableRole::kPoint, X.data(), kPointDim));
  }
  for (int j = 0; j < num_points; ++j) {
    for (int i = 0; i < num_cameras; ++i) {
      Eigen::Vector2d u;
      EXPECT_TRUE(ProjectBal(cams[i].data(), pts[j].data(), u.data(), nullptr, nullptr));
      const double outlier = (i + j) % 17 == 0 ? 30.0 : 1.0;
      u += outlier * noise_px * Eigen::Vector2d(normal(rng), normal(rng));
      scene.problem.AddFactor(std::make_unique<BalReprojectionFactor>(scene.cameras[i], scene.points[j], u), kernel);
    }
  }
  return scene;
}

// The residual of a point transformed by an SE(3) pose, P = R(w) X + t - m,
// over (pose kSe3, point). Left perturbation (R, t) <- Exp(dw, dt) (R, t)
// moves P to Exp(dw) P + J_l(dw) dt: dP/d(dw, dt) = [-[P]x, I]; dP/dX = R.
class TransformedPointFactor final : public Factor {
 public:
  TransformedPointFactor(int pose, int point, const Eigen::Vector3d& measured, double jacobian_error = 0.0)
      : Factor(3, {pose, point}), measured_(measured), jacobian_error_(jacobian_error) {}
  bool Evaluate(const double* const* values, double* residual, double* const* jacobians) const override {
    const Eigen::Matrix3d R = AngleAxisToRotationMatrix(Eigen::Map<const Eigen::Vector3d>(values[0]));
    const Eigen::Vector3d P =
        R * Eigen::Map<const Eigen::Vector3d>(values[1]) + Eigen::Map<const Eigen::Vector3d>(values[0] + 3);
    Eigen::Map<Eigen::Vector3d> r(residual);
    r = P - measured_;
    if (jacobians != nullptr && jacobians[0] != nullptr) {
      Eigen::Map<Eigen::Matrix<double, 3, 6, Eigen::RowMajor>> J(jacobians[0]);
      J.leftCols<3>() = -Hat(P);
      J.rightCols<3>() = Eigen::Matrix3d::Identity();
      J(0, 0) += jacobian_error_;  // A deliberately wrong entry, for the checker's own test.
    }
    if (jacobians != nullptr && jacobians[1] != nullptr) {
      Eigen::Map<Eigen::Matrix<double, 3, 3, Eigen::RowMajor>> J(jacobians[1]);
      J = R;
    }
    return true;
  }

 private:
  Eigen::Vector3d measured_;
  double jacobian_error_;
};

TEST(ProblemTest, IdsAreDenseAndValuesAreCopied) {
  Problem problem;
  double cam[9] = {0.1, 0.2, 0.3, 1, 2, 3, 500, 0, 0};
  double point[3] = {4, 5, 6};
  double pose[6] = {0, 0, 0, 1, 1, 1};
  double scalar[1] = {7};
  EXPECT_EQ(problem.AddVariable(Manifold::kBalCamera, VariableRole::kCamera, cam, 9), 0);
  EXPECT_EQ(problem.AddVariable(Manifold::kEuclidean, VariableRole::kPoint, point, 3), 1);
  EXPECT_EQ(problem.AddVariable(Manifold::kSe3, VariableRole::kPose, pose, 6), 2);
  EXPECT_EQ(problem.AddVariable(Manifold::kEuclidean, VariableRole::kOther, scalar, 1), 3);
  point[0] = -1.0;  // The problem holds its own copy.
  ASSERT_EQ(problem.num_variables(), 4);
  EXPECT_EQ(problem.dim(0), 9);
  EXPECT_EQ(problem.dim(2), 6);
  EXPECT_EQ(problem.dim(3), 1);
  EXPECT_EQ(problem.manifold(0), Manifold::kBalCamera);
  EXPECT_EQ(problem.manifold(2), Manifold::kSe3);
  EXPECT_EQ(problem.role(1), VariableRole::kPoint);
  EXPECT_EQ(problem.parameter_offset(0), 0);
  EXPECT_EQ(problem.parameter_offset(1), 9);
  EXPECT_EQ(problem.parameter_offset(2), 12);
  EXPECT_EQ(problem.parameter_offset(3), 18);
  ASSERT_EQ(problem.parameters().size(), 19u);
  EXPECT_EQ(problem.values(1)[0], 4.0);
  EXPECT_EQ(problem.values(3)[0], 7.0);
  EXPECT_EQ(problem.parameters()[12 + 3], 1.0);
  problem.mutable_values(1)[2] = 9.0;
  EXPECT_EQ(problem.parameters()[11], 9.0);

  const Eigen::Vector2d obs(1.0, 2.0);
  EXPECT_EQ(problem.num_factors(), 0);
  EXPECT_EQ(problem.AddFactor(std::make_unique<BalReprojectionFactor>(0, 1, obs)), 0);
  EXPECT_EQ(problem.AddFactor(std::make_unique<BalReprojectionFactor>(0, 1, obs), Kernel(LossType::kCauchy, 2.0)), 1);
  EXPECT_EQ(problem.num_factors(), 2);
  EXPECT_EQ(problem.kernel(0).type, LossType::kNone);  // The default kernel.
  EXPECT_EQ(problem.kernel(1).type, LossType::kCauchy);
  EXPECT_EQ(problem.kernel(1).scale, 2.0);
  problem.set_kernel(0, Kernel(LossType::kHuber, 3.0));
  EXPECT_EQ(problem.kernel(0).type, LossType::kHuber);
  EXPECT_EQ(problem.factor(1).residual_dim(), 2);
  EXPECT_EQ(problem.factor(1).variables(), (std::vector<int>{0, 1}));
  // Variables can still be added after factors; ids stay dense.
  EXPECT_EQ(problem.AddVariable(Manifold::kEuclidean, VariableRole::kPoint, point, 3), 4);
  EXPECT_EQ(problem.parameter_offset(4), 19);
}

TEST(ProblemTest, SetParametersReplacesTheSnapshot) {
  Scene scene = MakeScene(2, 3, 0.5, 1, RobustKernel());
  std::vector<double> p = scene.problem.parameters();
  for (double& x : p) x += 0.25;
  scene.problem.set_parameters(p);
  EXPECT_EQ(scene.problem.parameters(), p);
}

TEST(ProblemTest, FactorsOfListsTouchingFactorsInOrder) {
  Scene scene = MakeScene(3, 4, 0.5, 2, RobustKernel());
  Problem& problem = scene.problem;
  // Factors were added point by point, camera by camera: factor = 3 j + i.
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(problem.factors_of(scene.cameras[i]), (std::vector<int>{i, 3 + i, 6 + i, 9 + i}));
  }
  for (int j = 0; j < 4; ++j) {
    EXPECT_EQ(problem.factors_of(scene.points[j]), (std::vector<int>{3 * j, 3 * j + 1, 3 * j + 2}));
  }
  const double X[3] = {0, 0, 0};
  const int lonely = problem.AddVariable(Manifold::kEuclidean, VariableRole::kPoint, X, 3);
  EXPECT_TRUE(problem.factors_of(lonely).empty());
  const int f =
      problem.AddFactor(std::make_unique<BalReprojectionFactor>(scene.cameras[1], lonely, Eigen::Vector2d(0, 0)));
  EXPECT_EQ(problem.factors_of(lonely), (std::vector<int>{f}));
  EXPECT_EQ(problem.factors_of(scene.cameras[1]).back(), f);
}

// A removed factor keeps its id and reads as zero rows everywhere: no
// residual, no Jacobian, no objective, and no longer listed by its variables.
TEST(ProblemTest, RemovedFactorsReadAsZeroRowsAndKeepTheirIds) {
  Scene scene = MakeScene(3, 4, 0.5, 3, RobustKernel{LossType::kPseudoHuber, 1.0, KernelMode::kPerBlock});
  Problem& problem = scene.problem;
  const int f = 4;  // camera 1, point 1.
  const double before = problem.Objective();
  const double own = problem.FactorObjective(f);
  ASSERT_GT(own, 0.0);
  problem.RemoveFactor(f);
  EXPECT_TRUE(problem.IsRemoved(f));
  EXPECT_FALSE(problem.IsRemoved(f + 1));
  EXPECT_EQ(problem.num_factors(), 12);
  EXPECT_EQ(problem.num_removed_factors(), 1);
  EXPECT_EQ(problem.FactorObjective(f), 0.0);
  EXPECT_NEAR(problem.Objective(), before - own, 1e-12 * before);
  EXPECT_EQ(problem.factors_of(scene.cameras[1]), (std::vector<int>{1, 7, 10}));
  EXPECT_EQ(problem.factors_of(scene.points[1]), (std::vector<int>{3, 5}));
  double r[2] = {7.0, 7.0};
  double J0[2 * 9], J1[2 * 3];
  std::fill_n(J0, 18, 7.0);
  std::fill_n(J1, 6, 7.0);
  double* jac[2] = {J0, J1};
  ASSERT_TRUE(problem.Linearize(f, r, jac));
  for (double v : r) EXPECT_EQ(v, 0.0);
  for (double v : J0) EXPECT_EQ(v, 0.0);
  for (double v : J1) EXPECT_EQ(v, 0.0);
  // A constant variable's block is left alone, as for any factor.
  problem.SetConstant(scene.cameras[1], true);
  std::fill_n(J0, 18, 7.0);
  ASSERT_TRUE(problem.Linearize(f, r, jac));
  for (double v : J0) EXPECT_EQ(v, 7.0);
  // Removing again changes nothing; ids of later factors are unchanged.
  problem.RemoveFactor(f);
  EXPECT_EQ(problem.num_removed_factors(), 1);
  const double X[3] = {0, 0, 0};
  const int lonely = problem.AddVariable(Manifold::kEuclidean, VariableRole::kPoint, X, 3);
  EXPECT_EQ(problem.AddFactor(std::make_unique<BalReprojectionFactor>(scene.cameras[0], lonely, Eigen::Vector2d(0, 0))),
            12);
}

TEST(ProblemTest, VariableNamesCountWithinTheirRole) {
  Problem problem;
  const double cam[9] = {0, 0, 0, 0, 0, 0, 1, 0, 0};
  const double x[6] = {0, 0, 0, 0, 0, 0};
  const int c0 = problem.AddVariable(Manifold::kBalCamera, VariableRole::kCamera, cam, 9);
  const int p0 = problem.AddVariable(Manifold::kEuclidean, VariableRole::kPoint, x, 3);
  const int p1 = problem.AddVariable(Manifold::kEuclidean, VariableRole::kPoint, x, 3);
  const int c1 = problem.AddVariable(Manifold::kBalCamera, VariableRole::kCamera, cam, 9);
  const int pose0 = problem.AddVariable(Manifold::kSe3, VariableRole::kPose, x, 6);
  const int p2 = problem.AddVariable(Manifold::kEuclidean, VariableRole::kPoint, x, 3);
  EXPECT_EQ(problem.VariableName(c0), "camera 0");
  EXPECT_EQ(problem.VariableName(c1), "camera 1");
  EXPECT_EQ(problem.VariableName(p0), "point 0");
  EXPECT_EQ(problem.VariableName(p1), "point 1");
  EXPECT_EQ(problem.VariableName(p2), "point 2");
  EXPECT_EQ(problem.VariableName(pose0), "pose 0");
}

TEST(ProblemTest, ConstantVariablesGetNoJacobian) {
  Scene scene = MakeScene(2, 2, 0.5, 3, Kernel(LossType::kPseudoHuber, 1.0));
  Problem& problem = scene.problem;
  const int f = 1;  // Camera 1, point 0.
  const double sentinel = -777.0;
  auto linearize = [&](Eigen::Vector2d* r, CameraJacobian* J_cam, PointJacobian* J_point) {
    J_cam->setConstant(sentinel);
    J_point->setConstant(sentinel);
    double* jacobians[2] = {J_cam->data(), J_point->data()};
    return problem.Linearize(f, r->data(), jacobians);
  };
  Eigen::Vector2d r_free, r_const;
  CameraJacobian J_cam_free, J_cam_const;
  PointJacobian J_point_free, J_point_const;
  ASSERT_TRUE(linearize(&r_free, &J_cam_free, &J_point_free));
  EXPECT_NE(J_cam_free(0, 0), sentinel);

  problem.SetConstant(scene.cameras[1], true);
  EXPECT_TRUE(problem.IsConstant(scene.cameras[1]));
  EXPECT_FALSE(problem.IsConstant(scene.points[0]));
  ASSERT_TRUE(linearize(&r_const, &J_cam_const, &J_point_const));
  // The constant block's buffer is not written; the residual and the other
  // block are exactly what they were (robustification is per block).
  EXPECT_EQ(J_cam_const, CameraJacobian::Constant(sentinel));
  EXPECT_EQ(r_const, r_free);
  EXPECT_EQ(J_point_const, J_point_free);
  EXPECT_JACOBIANS_NEAR(problem, f, 1e-6, 1e-6);

  // Both constant: only the residual.
  problem.SetConstant(scene.points[0], true);
  ASSERT_TRUE(linearize(&r_const, &J_cam_const, &J_point_const));
  EXPECT_EQ(J_cam_const, CameraJacobian::Constant(sentinel));
  EXPECT_EQ(J_point_const, PointJacobian::Constant(sentinel));
  EXPECT_EQ(r_const, r_free);

  // Back to variable: the Jacobian is filled again.
  problem.SetConstant(scene.cameras[1], false);
  problem.SetConstant(scene.points[0], false);
  ASSERT_TRUE(linearize(&r_const, &J_cam_const, &J_point_const));
  EXPECT_EQ(J_cam_const, J_cam_free);
}

TEST(ProblemTest, LinearizeSkipsNullJacobianPointers) {
  Scene scene = MakeScene(1, 1, 0.5, 4, Kernel(LossType::kCauchy, 2.0));
  const Problem& problem = scene.problem;
  Eigen::Vector2d r_all, r_none, r_point;
  CameraJacobian J_cam;
  PointJacobian J_point_all, J_point;
  double* all[2] = {J_cam.data(), J_point_all.data()};
  double* point_only[2] = {nullptr, J_point.data()};
  ASSERT_TRUE(problem.Linearize(0, r_all.data(), all));
  ASSERT_TRUE(problem.Linearize(0, r_none.data(), nullptr));
  ASSERT_TRUE(problem.Linearize(0, r_point.data(), point_only));
  EXPECT_EQ(r_none, r_all);
  EXPECT_EQ(r_point, r_all);
  EXPECT_EQ(J_point, J_point_all);
}

TEST(ProblemTest, LinearizeAtASnapshotEqualsLinearizeAfterSetParameters) {
  Scene scene = MakeScene(2, 3, 0.5, 5, Kernel(LossType::kHuber, 1.0));
  Problem& problem = scene.problem;
  const std::vector<double> original = problem.parameters();
  std::vector<double> moved = original;
  for (size_t i = 0; i < moved.size(); ++i) moved[i] += 1e-3 * std::sin(static_cast<double>(i));
  for (int f = 0; f < problem.num_factors(); ++f) {
    Eigen::Vector2d r_snapshot, r_set;
    CameraJacobian J_cam_snapshot, J_cam_set;
    PointJacobian J_point_snapshot, J_point_set;
    double* jac_snapshot[2] = {J_cam_snapshot.data(), J_point_snapshot.data()};
    double* jac_set[2] = {J_cam_set.data(), J_point_set.data()};
    ASSERT_TRUE(problem.Linearize(f, r_snapshot.data(), jac_snapshot, moved.data()));
    EXPECT_EQ(problem.parameters(), original);  // A snapshot does not move the problem.
    problem.set_parameters(moved);
    ASSERT_TRUE(problem.Linearize(f, r_set.data(), jac_set));
    problem.set_parameters(original);
    EXPECT_EQ(r_snapshot, r_set);
    EXPECT_EQ(J_cam_snapshot, J_cam_set);
    EXPECT_EQ(J_point_snapshot, J_point_set);
  }
}

TEST(ProblemTest, PlusEuclideanAddsAndMayAlias) {
  for (int dim : {1, 3, 7}) {
    std::vector<double> x(dim), delta(dim), out(dim);
    for (int i = 0; i < dim; ++i) x[i] = 0.5 * i - 1.0, delta[i] = 0.1 * (i + 1);
    Problem::Plus(Manifold::kEuclidean, dim, x.data(), delta.data(), out.data());
    for (int i = 0; i < dim; ++i) EXPECT_EQ(out[i], x[i] + delta[i]);
    std::vector<double> aliased = x;
    Problem::Plus(Manifold::kEuclidean, dim, aliased.data(), delta.data(), aliased.data());
    EXPECT_EQ(aliased, out);
  }
}

TEST(ProblemTest, PlusBalCameraLeftMultipliesTheRotationAndAddsTheRest) {
  std::mt19937 rng(6);
  for (double dtheta : {0.0, 1e-12, 1e-6, 1e-2, 0.7, 3.0}) {
    for (double theta : {0.0, 1e-9, 0.4, 3.1}) {
      BalCamera x, delta;
      x << theta * RandomUnit(&rng), 1.0, -2.0, 3.0, 700.0, -0.1, 0.02;
      delta << dtheta * RandomUnit(&rng), 0.1, 0.2, -0.3, 5.0, 0.01, -1e-3;
      BalCamera out;
      Problem::Plus(Manifold::kBalCamera, 9, x.data(), delta.data(), out.data());
      const Eigen::Matrix3d expected =
          AngleAxisToRotationMatrix(delta.head<3>()) * AngleAxisToRotationMatrix(x.head<3>());
      EXPECT_LT((AngleAxisToRotationMatrix(out.head<3>()) - expected).cwiseAbs().maxCoeff(), 2e-15);
      EXPECT_LE(out.head<3>().norm(), 3.14159265358979324);
      for (int i = 3; i < 9; ++i) EXPECT_EQ(out[i], x[i] + delta[i]) << "parameter " << i;
      BalCamera aliased = x;
      Problem::Plus(Manifold::kBalCamera, 9, aliased.data(), delta.data(), aliased.data());
      EXPECT_EQ(aliased, out);
    }
  }
}

TEST(ProblemTest, PlusSe3IsLeftMultiplicationByTheExponential) {
  std::mt19937 rng(7);
  std::normal_distribution<double> normal(0.0, 1.0);
  for (double dtheta : {0.0, 1e-12, 1e-6, 1e-2, 0.7, 3.0}) {
    for (double theta : {0.0, 0.4, 3.1}) {
      Eigen::Matrix<double, 6, 1> x, delta, out;
      x << theta * RandomUnit(&rng), 2.0 * normal(rng), 2.0 * normal(rng), 2.0 * normal(rng);
      delta << dtheta * RandomUnit(&rng), normal(rng), normal(rng), normal(rng);
      Problem::Plus(Manifold::kSe3, 6, x.data(), delta.data(), out.data());
      const Eigen::Vector3d w = x.head<3>(), t = x.tail<3>(), dw = delta.head<3>(), dt = delta.tail<3>();
      const Eigen::Matrix3d R = AngleAxisToRotationMatrix(w), dR = AngleAxisToRotationMatrix(dw);
      const Eigen::Matrix3d R_out = AngleAxisToRotationMatrix(out.head<3>());
      // The documented rule: R' = Exp(dw) R, t' = Exp(dw) t + J_l(dw) dt.
      EXPECT_LT((R_out - dR * R).cwiseAbs().maxCoeff(), 2e-15) << "dtheta " << dtheta;
      EXPECT_LT((out.tail<3>() - (dR * t + LeftJacobian(dw) * dt)).norm(), 1e-14 * (1.0 + t.norm() + dt.norm()));
      // Independently: T' = expm(xi^) T with the 4x4 twist xi^ = [[dw]x dt; 0 0].
      Eigen::Matrix4d twist = Eigen::Matrix4d::Zero(), T = Eigen::Matrix4d::Identity();
      twist.topLeftCorner<3, 3>() = Hat(dw);
      twist.topRightCorner<3, 1>() = dt;
      T.topLeftCorner<3, 3>() = R;
      T.topRightCorner<3, 1>() = t;
      const Eigen::Matrix4d T_out = twist.exp() * T;
      EXPECT_LT((R_out - T_out.topLeftCorner<3, 3>()).cwiseAbs().maxCoeff(), 1e-13) << "dtheta " << dtheta;
      EXPECT_LT((out.tail<3>() - T_out.topRightCorner<3, 1>()).norm(), 1e-13 * (1.0 + t.norm() + dt.norm()))
          << "dtheta " << dtheta;
      Eigen::Matrix<double, 6, 1> aliased = x;
      Problem::Plus(Manifold::kSe3, 6, aliased.data(), delta.data(), aliased.data());
      EXPECT_EQ(aliased, out);
    }
  }
}

TEST(ProblemTest, ObjectiveIsTheSumOfKernelObjectivesAndCostIsHalf) {
  for (const RobustKernel& kernel : {RobustKernel(),
                                     Kernel(LossType::kHuber, 1.0),
                                     Kernel(LossType::kPseudoHuber, 2.0),
                                     Kernel(LossType::kCauchy, 0.5, KernelMode::kPerComponent)}) {
    Scene scene = MakeScene(4, 10, 1.0, 8, kernel);
    const Problem& problem = scene.problem;
    double expected = 0.0, from_linearize = 0.0;
    for (int f = 0; f < problem.num_factors(); ++f) {
      double r[2];
      const double* values[2] = {problem.values(problem.factor(f).variables()[0]),
                                 problem.values(problem.factor(f).variables()[1])};
      ASSERT_TRUE(problem.factor(f).Evaluate(values, r, nullptr));
      expected += problem.kernel(f).ObjectiveOf(2, r);
      // The robustified residual's squared norm is the same summand.
      ASSERT_TRUE(problem.Linearize(f, r, nullptr));
      from_linearize += r[0] * r[0] + r[1] * r[1];
    }
    for (int threads : {1, 2, 3}) {
      const double objective = problem.Objective(threads);
      EXPECT_NEAR(objective, expected, 1e-12 * expected) << LossTypeName(kernel.type) << " threads " << threads;
      EXPECT_NEAR(objective, from_linearize, 1e-12 * expected) << LossTypeName(kernel.type);
      EXPECT_EQ(problem.Cost(threads), 0.5 * objective);
    }
  }
  Problem empty;
  EXPECT_EQ(empty.Objective(), 0.0);
  EXPECT_EQ(empty.Objective(4), 0.0);
  EXPECT_EQ(empty.Cost(), 0.0);
}

// Linearize's objective is FactorObjective's C, from the evaluation that
// gives the Jacobian, for either robustification, with or without a
// Jacobian, and 0 for a removed factor.
TEST(ProblemTest, LinearizeReturnsTheFactorObjectiveOfTheSameEvaluation) {
  for (const RobustKernel& kernel : {RobustKernel(), Kernel(LossType::kPseudoHuber, 2.0),
                                     Kernel(LossType::kCauchy, 0.5, KernelMode::kPerComponent)}) {
    Scene scene = MakeScene(4, 10, 1.0, 8, kernel);
    Problem& problem = scene.problem;
    for (Robustification how : {Robustification::kSqrtCost, Robustification::kIrls}) {
      for (int f = 0; f < problem.num_factors(); ++f) {
        double r[2], J0[2 * 9], J1[2 * 3];
        double* jac[2] = {J0, J1};
        double with = -1.0, without = -1.0;
        ASSERT_TRUE(problem.Linearize(f, r, jac, nullptr, how, &with));
        ASSERT_TRUE(problem.Linearize(f, r, nullptr, nullptr, how, &without));
        EXPECT_NEAR(with, problem.FactorObjective(f), 1e-14 * problem.FactorObjective(f)) << LossTypeName(kernel.type);
        EXPECT_EQ(with, without);
      }
    }
    problem.RemoveFactor(0);
    double r[2], objective = -1.0;
    ASSERT_TRUE(problem.Linearize(0, r, nullptr, nullptr, Robustification::kIrls, &objective));
    EXPECT_EQ(objective, 0.0);
  }
}

TEST(ProblemTest, ObjectiveAtASnapshotLeavesTheProblemAlone) {
  Scene scene = MakeScene(3, 5, 1.0, 9, Kernel(LossType::kPseudoHuber, 1.0));
  Problem& problem = scene.problem;
  const std::vector<double> original = problem.parameters();
  std::vector<double> moved = original;
  for (size_t i = 0; i < moved.size(); ++i) moved[i] += 1e-2 * std::cos(static_cast<double>(i));
  const double at_snapshot = problem.Objective(2, moved.data());
  EXPECT_EQ(problem.parameters(), original);
  EXPECT_NE(at_snapshot, problem.Objective(2));
  problem.set_parameters(moved);
  EXPECT_EQ(problem.Objective(2), at_snapshot);
  EXPECT_EQ(problem.Cost(2, original.data()), 0.5 * problem.Objective(2, original.data()));
}

TEST(ProblemTest, PointOnTheCameraPlaneMakesObjectiveInfinite) {
  Scene scene = MakeScene(2, 10, 1.0, 10, Kernel(LossType::kCauchy, 1.0));
  Problem& problem = scene.problem;
  ASSERT_TRUE(std::isfinite(problem.Objective()));
  // A camera with R = I and t.z = 5 and a point at z = -5: P.z == 0 exactly.
  const double cam[9] = {0, 0, 0, 0.5, -1.0, 5.0, 800.0, 0.0, 0.0};
  const double on_plane[3] = {1.0, 2.0, -5.0};
  const int c = problem.AddVariable(Manifold::kBalCamera, VariableRole::kCamera, cam, 9);
  const int p = problem.AddVariable(Manifold::kEuclidean, VariableRole::kPoint, on_plane, 3);
  const int bad = problem.AddFactor(std::make_unique<BalReprojectionFactor>(c, p, Eigen::Vector2d(0, 0)));
  double r[2];
  EXPECT_FALSE(problem.Linearize(bad, r, nullptr));
  for (int threads : {1, 2, 3, 4, 8}) {
    EXPECT_EQ(problem.Objective(threads), std::numeric_limits<double>::infinity()) << "threads " << threads;
    EXPECT_EQ(problem.Cost(threads), std::numeric_limits<double>::infinity());
  }
}

TEST(ProblemTest, UndefinedResidualAnywhereMakesObjectiveInfiniteForEveryThreadCount) {
  // The undefined factor sits first, in the middle, or last, so that every
  // chunk position is exercised for some thread count.
  const int n = 24;
  for (int bad = 0; bad < n; bad += 5) {
    Problem problem;
    const double cam[9] = {0, 0, 0, 0.5, -1.0, 5.0, 800.0, 0.0, 0.0};
    const double good[3] = {1.0, 2.0, -8.0}, on_plane[3] = {1.0, 2.0, -5.0};
    const int c = problem.AddVariable(Manifold::kBalCamera, VariableRole::kCamera, cam, 9);
    const int p_good = problem.AddVariable(Manifold::kEuclidean, VariableRole::kPoint, good, 3);
    const int p_bad = problem.AddVariable(Manifold::kEuclidean, VariableRole::kPoint, on_plane, 3);
    for (int f = 0; f < n; ++f) {
      problem.AddFactor(std::make_unique<BalReprojectionFactor>(c, f == bad ? p_bad : p_good, Eigen::Vector2d(1, 1)),
                        Kernel(LossType::kPseudoHuber, 1.0));
    }
    for (int threads : {1, 2, 3, 5, 8, 32}) {
      EXPECT_EQ(problem.Objective(threads), std::numeric_limits<double>::infinity())
          << "bad factor " << bad << " threads " << threads;
    }
  }
  // The last factor too.
  Problem problem;
  const double cam[9] = {0, 0, 0, 0.5, -1.0, 5.0, 800.0, 0.0, 0.0};
  const double good[3] = {1.0, 2.0, -8.0}, on_plane[3] = {1.0, 2.0, -5.0};
  const int c = problem.AddVariable(Manifold::kBalCamera, VariableRole::kCamera, cam, 9);
  const int p_good = problem.AddVariable(Manifold::kEuclidean, VariableRole::kPoint, good, 3);
  const int p_bad = problem.AddVariable(Manifold::kEuclidean, VariableRole::kPoint, on_plane, 3);
  for (int f = 0; f < n; ++f)
    problem.AddFactor(std::make_unique<BalReprojectionFactor>(c, p_good, Eigen::Vector2d(1, 1)));
  problem.AddFactor(std::make_unique<BalReprojectionFactor>(c, p_bad, Eigen::Vector2d(1, 1)));
  for (int threads : {1, 2, 3, 5, 8}) {
    EXPECT_EQ(problem.Objective(threads), std::numeric_limits<double>::infinity()) << "threads " << threads;
  }
}

TEST(ProblemTest, NonFiniteResidualIsReportedByLinearizeAndObjective) {
  Scene scene = MakeScene(2, 3, 1.0, 11, Kernel(LossType::kHuber, 1.0));
  Problem& problem = scene.problem;
  problem.mutable_values(scene.points[1])[0] = std::numeric_limits<double>::quiet_NaN();
  const int f = problem.factors_of(scene.points[1])[0];
  double r[2];
  CameraJacobian J_cam;
  PointJacobian J_point;
  double* jacobians[2] = {J_cam.data(), J_point.data()};
  EXPECT_FALSE(problem.Linearize(f, r, nullptr));
  EXPECT_FALSE(problem.Linearize(f, r, jacobians));
  for (int threads : {1, 2, 4}) EXPECT_EQ(problem.Objective(threads), std::numeric_limits<double>::infinity());
  problem.mutable_values(scene.points[1])[0] = std::numeric_limits<double>::infinity();
  EXPECT_FALSE(problem.Linearize(f, r, nullptr));
  EXPECT_EQ(problem.Objective(), std::numeric_limits<double>::infinity());
}

TEST(ProblemTest, LinearizeAgreesWithObjectiveWhenTheSquaredResidualOverflows) {
  // R = I, t = 0, k1 = k2 = 0, P = (1, 0, -1e-153): u = f p = 5e155 is finite,
  // but |r|^2 = 2.5e311 overflows. Contract: Linearize returns true only with a
  // finite residual, and then |r|^2 is the factor's term of Objective().
  // (Checking only each entry would let s = inf through to the kernels, which
  // then return r = 0 or NaN; Linearize checks s itself.)
  for (LossType type : {LossType::kNone, LossType::kHuber, LossType::kPseudoHuber, LossType::kCauchy}) {
    for (KernelMode mode : {KernelMode::kPerBlock, KernelMode::kPerComponent}) {
      Problem problem;
      const double cam[9] = {0, 0, 0, 0, 0, 0, 500.0, 0.0, 0.0};
      const double X[3] = {1.0, 0.0, -1e-153};
      const int c = problem.AddVariable(Manifold::kBalCamera, VariableRole::kCamera, cam, 9);
      const int p = problem.AddVariable(Manifold::kEuclidean, VariableRole::kPoint, X, 3);
      problem.AddFactor(std::make_unique<BalReprojectionFactor>(c, p, Eigen::Vector2d(0, 0)), Kernel(type, 1.0, mode));
      double r[2];
      if (!problem.Linearize(0, r, nullptr)) continue;
      const std::string what =
          std::string(LossTypeName(type)) + (mode == KernelMode::kPerBlock ? " per block" : " per component");
      EXPECT_TRUE(std::isfinite(r[0]) && std::isfinite(r[1])) << what << ": r = " << r[0] << ", " << r[1];
      // Both may be +inf for "none", where the objective itself overflows.
      const double norm2 = r[0] * r[0] + r[1] * r[1];
      EXPECT_EQ(norm2, problem.Objective()) << what << ": r = " << r[0] << ", " << r[1];
    }
  }
}

TEST(ProblemTest, ObjectiveIsDeterministicPerThreadCountAndConsistentAcrossThem) {
  // ~2000 factors of mixed magnitude (outliers), so that summation order
  // shows in the last bits.
  Scene scene = MakeScene(10, 200, 2.0, 12, Kernel(LossType::kPseudoHuber, 1.0));
  const Problem& problem = scene.problem;
  const double reference = problem.Objective(1);
  ASSERT_TRUE(std::isfinite(reference));
  for (int threads : {1, 2, 3, 4, 7, 16}) {
    const double first = problem.Objective(threads);
    // Same thread count: the same chunks reduced in the same order, bitwise.
    for (int run = 0; run < 10; ++run) EXPECT_EQ(problem.Objective(threads), first) << "threads " << threads;
    // Different thread counts: a different summation order of ~2000 positive
    // terms, whose rounding error is below n eps ~ 5e-13 relative.
    EXPECT_NEAR(first, reference, 1e-12 * reference) << "threads " << threads;
  }
}

TEST(ProblemTest, NumericCheckPassesForSe3FactorsWithEveryKernel) {
  std::mt19937 rng(13);
  std::normal_distribution<double> normal(0.0, 1.0);
  for (LossType type : {LossType::kNone, LossType::kHuber, LossType::kPseudoHuber, LossType::kCauchy}) {
    for (KernelMode mode : {KernelMode::kPerBlock, KernelMode::kPerComponent}) {
      Problem problem;
      for (int i = 0; i < 10; ++i) {
        Eigen::Matrix<double, 6, 1> pose;
        pose << (i == 0 ? 1e-10 : 0.3 * i) * RandomUnit(&rng), normal(rng), normal(rng), normal(rng);
        const Eigen::Vector3d X(normal(rng), normal(rng), normal(rng));
        const int v_pose = problem.AddVariable(Manifold::kSe3, VariableRole::kPose, pose.data(), 6);
        const int v_point = problem.AddVariable(Manifold::kEuclidean, VariableRole::kPoint, X.data(), 3);
        const Eigen::Vector3d measured(normal(rng), normal(rng), normal(rng));
        problem.AddFactor(std::make_unique<TransformedPointFactor>(v_pose, v_point, measured), Kernel(type, 0.7, mode));
      }
      for (int f = 0; f < problem.num_factors(); ++f) {
        EXPECT_JACOBIANS_NEAR(problem, f, 1e-6, 1e-6) << LossTypeName(type);
      }
    }
  }
}

TEST(ProblemTest, NumericCheckDetectsAWrongJacobianAndPrintsBothMatrices) {
  Problem problem;
  const double pose[6] = {0.1, 0.2, 0.3, 1.0, 2.0, 3.0};
  const double X[3] = {0.5, -0.5, 2.0};
  const int v_pose = problem.AddVariable(Manifold::kSe3, VariableRole::kPose, pose, 6);
  const int v_point = problem.AddVariable(Manifold::kEuclidean, VariableRole::kPoint, X, 3);
  // An error of 1e-4 in one entry of size ~2: well above rel_tol 1e-6.
  problem.AddFactor(std::make_unique<TransformedPointFactor>(v_pose, v_point, Eigen::Vector3d(1, 2, 3), 1e-4),
                    Kernel(LossType::kCauchy, 1.0));
  const ::testing::AssertionResult result = testing::JacobiansNear(problem, 0, 1e-6, 1e-6);
  EXPECT_FALSE(result);
  const std::string message = result.message();
  EXPECT_NE(message.find("analytic:"), std::string::npos) << message;
  EXPECT_NE(message.find("numeric:"), std::string::npos) << message;
  EXPECT_NE(message.find("pose 0"), std::string::npos) << message;
  // Holding the pose constant leaves only the (correct) point block in the
  // robustified pass, but the raw pass still checks every block.
  problem.SetConstant(v_pose, true);
  const ::testing::AssertionResult constant_pose = testing::JacobiansNear(problem, 0, 1e-6, 1e-6);
  EXPECT_FALSE(constant_pose);
  EXPECT_NE(std::string(constant_pose.message()).find("raw"), std::string::npos) << constant_pose.message();
  // The correct factor passes with the pose constant as well.
  problem.AddFactor(std::make_unique<TransformedPointFactor>(v_pose, v_point, Eigen::Vector3d(1, 2, 3)));
  EXPECT_JACOBIANS_NEAR(problem, 1, 1e-6, 1e-6);
  // Out-of-range factor ids and undefined residuals are failures, not crashes.
  EXPECT_FALSE(testing::JacobiansNear(problem, 2, 1e-6, 1e-6));
  EXPECT_FALSE(testing::JacobiansNear(problem, -1, 1e-6, 1e-6));
  const double cam[9] = {0, 0, 0, 0.5, -1.0, 5.0, 800.0, 0.0, 0.0};
  const double on_plane[3] = {1.0, 2.0, -5.0};
  const int c = problem.AddVariable(Manifold::kBalCamera, VariableRole::kCamera, cam, 9);
  const int p = problem.AddVariable(Manifold::kEuclidean, VariableRole::kPoint, on_plane, 3);
  const int bad = problem.AddFactor(std::make_unique<BalReprojectionFactor>(c, p, Eigen::Vector2d(0, 0)));
  EXPECT_FALSE(testing::JacobiansNear(problem, bad, 1e-6, 1e-6));
}

TEST(ProblemDeathTest, BadIdsAndSizesAreBugs) {
  GTEST_FLAG_SET(death_test_style, "threadsafe");
  Problem problem;
  const double cam[9] = {0, 0, 0, 0, 0, -5, 500, 0, 0};
  const double X[3] = {0, 0, 0};
  const int c = problem.AddVariable(Manifold::kBalCamera, VariableRole::kCamera, cam, 9);
  EXPECT_DEATH(problem.AddFactor(std::make_unique<BalReprojectionFactor>(c, 5, Eigen::Vector2d(0, 0))),
               "unknown variable 5");
  EXPECT_DEATH(problem.AddVariable(Manifold::kBalCamera, VariableRole::kCamera, cam, 6), "BAL camera needs 9");
  EXPECT_DEATH(problem.AddVariable(Manifold::kSe3, VariableRole::kPose, cam, 7), "SE\\(3\\) pose needs 6");
  EXPECT_DEATH(problem.AddVariable(Manifold::kEuclidean, VariableRole::kPoint, X, 0), "RISE_CHECK");
  EXPECT_DEATH(problem.set_parameters(std::vector<double>(3, 0.0)), "3 vs 9");
}

}  // namespace
}  // namespace rise
