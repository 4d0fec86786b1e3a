// SPDX-License-Identifier: BSD-3-Clause
// ProjectPinholeRadTan and PinholeReprojectionFactor: the projection against
// cv::projectPoints, analytic Jacobians (pose, intrinsics, point) against
// central differences through Problem::Plus on seeded random cameras (plus
// strong distortion, near-axis and near-camera points, tiny rotations),
// sigma scaling, points behind the camera, and a small Problem in which batch
// dog-leg recovers a perturbed pose.
#include "rise/model/pinhole_reprojection_factor.h"

#include <cmath>
#include <memory>
#include <random>
#include <vector>

#include <Eigen/Core>
#include <gtest/gtest.h>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>

#include "rise/core/se3.h"
#include "rise/core/so3.h"
#include "rise/model/problem.h"
#include "rise/solve/batch_solvers.h"

#include "testing/numeric_jacobian.h"

namespace rise {
namespace {

double Uniform(std::mt19937* rng, double lo, double hi) {
  return std::uniform_real_distribution<double>(lo, hi)(*rng);
}

Eigen::Vector3d RandomVector(std::mt19937* rng, double scale) {
  return Eigen::Vector3d(Uniform(rng, -scale, scale), Uniform(rng, -scale, scale), Uniform(rng, -scale, scale));
}

// Moderate distortion, as a real calibrated lens (|dx| of a few percent at the
// image corner).
PinholeIntrinsics RandomIntrinsics(std::mt19937* rng) {
  PinholeIntrinsics k;
  k << Uniform(rng, 300, 900), Uniform(rng, 300, 900), Uniform(rng, 250, 400), Uniform(rng, 200, 300),
      Uniform(rng, -0.3, 0.1), Uniform(rng, -0.1, 0.1), Uniform(rng, -0.01, 0.01), Uniform(rng, -0.01, 0.01),
      Uniform(rng, -0.05, 0.05);
  return k;
}

// A world point in front of camera `pose`, at camera coordinates (x z, y z, z).
Eigen::Vector3d PointInFront(const Vector6d& pose, double x, double y, double z) {
  const Eigen::Vector3d P(x * z, y * z, z);
  return AngleAxisToRotationMatrix(pose.head<3>()).transpose() * (P - pose.tail<3>());
}

Vector6d RandomPose(std::mt19937* rng, double angle) {
  Vector6d pose;
  pose << RandomVector(rng, 1.0).normalized() * angle, RandomVector(rng, 3.0);
  return pose;
}

// Adds (pose, intrinsics, point) and a factor observing `observed`; returns the factor id.
int AddScene(Problem* problem,
             const Vector6d& pose,
             const PinholeIntrinsics& k,
             const Eigen::Vector3d& X,
             const Eigen::Vector2d& observed,
             double sigma = 1.0) {
  const int p = problem->AddVariable(Manifold::kSe3, VariableRole::kPose, pose.data(), 6);
  const int c = problem->AddVariable(Manifold::kEuclidean, VariableRole::kOther, k.data(), 9);
  const int x = problem->AddVariable(Manifold::kEuclidean, VariableRole::kPoint, X.data(), 3);
  return problem->AddFactor(std::make_unique<PinholeReprojectionFactor>(p, c, x, observed, sigma));
}

TEST(PinholeReprojectionFactorTest, DescribesItsVariables) {
  const PinholeReprojectionFactor factor(2, 0, 7, Eigen::Vector2d(1.5, 2.5), 2.0);
  EXPECT_EQ(factor.residual_dim(), 2);
  EXPECT_EQ(factor.variables(), (std::vector<int>{2, 0, 7}));
  EXPECT_EQ(factor.observed(), Eigen::Vector2d(1.5, 2.5));
}

TEST(PinholeReprojectionFactorTest, ProjectionEqualsOpenCvProjectPoints) {
  std::mt19937 rng(7);
  for (int trial = 0; trial < 200; ++trial) {
    const Vector6d pose = RandomPose(&rng, Uniform(&rng, 0.0, 3.0));
    const PinholeIntrinsics k = RandomIntrinsics(&rng);
    const Eigen::Vector3d X = PointInFront(pose, Uniform(&rng, -0.6, 0.6), Uniform(&rng, -0.5, 0.5), Uniform(&rng, 0.5, 20));
    Eigen::Vector2d u;
    ASSERT_TRUE(ProjectPinholeRadTan(pose.data(), k.data(), X.data(), u.data(), nullptr, nullptr, nullptr));

    const std::vector<cv::Point3d> object{cv::Point3d(X.x(), X.y(), X.z())};
    const cv::Vec3d rvec(pose[0], pose[1], pose[2]), tvec(pose[3], pose[4], pose[5]);
    const cv::Matx33d K(k[0], 0, k[2], 0, k[1], k[3], 0, 0, 1);
    const std::vector<double> dist{k[4], k[5], k[6], k[7], k[8]};
    std::vector<cv::Point2d> image;
    cv::projectPoints(object, rvec, tvec, K, dist, image);
    ASSERT_EQ(image.size(), 1u);
    EXPECT_NEAR(u.x(), image[0].x, 1e-9) << "trial " << trial;
    EXPECT_NEAR(u.y(), image[0].y, 1e-9) << "trial " << trial;
  }
}

TEST(PinholeReprojectionFactorTest, AnalyticJacobiansMatchCentralDifferences) {
  std::mt19937 rng(11);
  for (int trial = 0; trial < 100; ++trial) {
    Problem problem;
    const Vector6d pose = RandomPose(&rng, Uniform(&rng, 0.0, 3.0));
    const PinholeIntrinsics k = RandomIntrinsics(&rng);
    const Eigen::Vector3d X = PointInFront(pose, Uniform(&rng, -0.6, 0.6), Uniform(&rng, -0.5, 0.5), Uniform(&rng, 1, 20));
    const int f = AddScene(&problem, pose, k, X, Eigen::Vector2d(320, 240), Uniform(&rng, 0.5, 3.0));
    ASSERT_JACOBIANS_NEAR(problem, f, 1e-6, 1e-6) << "trial " << trial;
  }
}

TEST(PinholeReprojectionFactorTest, JacobiansAtEdgeCases) {
  std::mt19937 rng(3);
  PinholeIntrinsics strong;
  strong << 500, 480, 320, 240, -0.45, 0.25, 0.02, -0.015, -0.08;
  struct Case {
    const char* name;
    double angle, x, y, z;
    PinholeIntrinsics k;
  };
  const Case cases[] = {
      {"tiny rotation", 1e-9, 0.3, -0.2, 5.0, RandomIntrinsics(&rng)},
      {"zero rotation", 0.0, -0.4, 0.1, 3.0, RandomIntrinsics(&rng)},
      {"on the optical axis", 0.7, 0.0, 0.0, 4.0, RandomIntrinsics(&rng)},
      {"near the camera", 1.2, 0.2, 0.3, 0.05, RandomIntrinsics(&rng)},
      {"strong distortion at the corner", 2.0, 0.6, 0.45, 6.0, strong},
  };
  for (const Case& c : cases) {
    Problem problem;
    const Vector6d pose = RandomPose(&rng, c.angle);
    const int f = AddScene(&problem, pose, c.k, PointInFront(pose, c.x, c.y, c.z), Eigen::Vector2d(100, 50));
    ASSERT_JACOBIANS_NEAR(problem, f, 1e-6, 1e-6) << c.name;
  }
}

TEST(PinholeReprojectionFactorTest, ResidualIsProjectionMinusObservedOverSigma) {
  std::mt19937 rng(5);
  const Vector6d pose = RandomPose(&rng, 0.5);
  const PinholeIntrinsics k = RandomIntrinsics(&rng);
  const Eigen::Vector3d X = PointInFront(pose, 0.1, 0.2, 4.0);
  Eigen::Vector2d u;
  Eigen::Matrix<double, 2, 6, Eigen::RowMajor> du_dpose;
  Eigen::Matrix<double, 2, 9, Eigen::RowMajor> du_dk;
  Eigen::Matrix<double, 2, 3, Eigen::RowMajor> du_dX;
  ASSERT_TRUE(ProjectPinholeRadTan(pose.data(), k.data(), X.data(), u.data(), du_dpose.data(), du_dk.data(), du_dX.data()));

  const Eigen::Vector2d observed(300.0, 200.0);
  const PinholeReprojectionFactor factor(0, 1, 2, observed, 2.0);
  const double* values[3] = {pose.data(), k.data(), X.data()};
  Eigen::Vector2d r;
  Eigen::Matrix<double, 2, 6, Eigen::RowMajor> dr_dpose;
  Eigen::Matrix<double, 2, 9, Eigen::RowMajor> dr_dk;
  Eigen::Matrix<double, 2, 3, Eigen::RowMajor> dr_dX;
  double* jacobians[3] = {dr_dpose.data(), nullptr, dr_dX.data()};  // The intrinsics block is optional.
  ASSERT_TRUE(factor.Evaluate(values, r.data(), jacobians));
  EXPECT_LT((r - (u - observed) / 2.0).norm(), 1e-12);
  EXPECT_LT((dr_dpose - du_dpose / 2.0).norm(), 1e-12);
  EXPECT_LT((dr_dX - du_dX / 2.0).norm(), 1e-12);
  jacobians[1] = dr_dk.data();
  ASSERT_TRUE(factor.Evaluate(values, r.data(), jacobians));
  EXPECT_LT((dr_dk - du_dk / 2.0).norm(), 1e-12);
}

TEST(PinholeReprojectionFactorTest, PointsOnOrBehindTheCameraAreUndefined) {
  const Vector6d pose = Vector6d::Zero();
  PinholeIntrinsics k;
  k << 500, 500, 320, 240, 0, 0, 0, 0, 0;
  const PinholeReprojectionFactor factor(0, 1, 2, Eigen::Vector2d(0, 0));
  for (const double z : {-2.0, -1e-12, 0.0}) {
    const Eigen::Vector3d X(0.1, 0.2, z);
    const double* values[3] = {pose.data(), k.data(), X.data()};
    Eigen::Vector2d r;
    EXPECT_FALSE(factor.Evaluate(values, r.data(), nullptr)) << "z = " << z;
  }
  const Eigen::Vector3d X(0.1, 0.2, std::nan(""));
  const double* values[3] = {pose.data(), k.data(), X.data()};
  Eigen::Vector2d r;
  EXPECT_FALSE(factor.Evaluate(values, r.data(), nullptr));
}

// Known points and intrinsics (constant), one pose perturbed by ~6 degrees and
// 0.3 m: dog-leg on the exact observations must return to the true pose.
TEST(PinholeReprojectionFactorTest, BatchDogLegRecoversAPerturbedPose) {
  std::mt19937 rng(21);
  const Vector6d truth = RandomPose(&rng, 0.8);
  const PinholeIntrinsics k = RandomIntrinsics(&rng);
  Problem problem;
  Vector6d start = truth;
  start.head<3>() += Eigen::Vector3d(0.06, -0.05, 0.07);
  start.tail<3>() += Eigen::Vector3d(0.2, -0.1, 0.2);
  const int pose = problem.AddVariable(Manifold::kSe3, VariableRole::kPose, start.data(), 6);
  const int intrinsics = problem.AddVariable(Manifold::kEuclidean, VariableRole::kOther, k.data(), 9);
  problem.SetConstant(intrinsics, true);
  for (int i = 0; i < 30; ++i) {
    const Eigen::Vector3d X = PointInFront(truth, Uniform(&rng, -0.5, 0.5), Uniform(&rng, -0.4, 0.4), Uniform(&rng, 3, 8));
    Eigen::Vector2d u;
    ASSERT_TRUE(ProjectPinholeRadTan(truth.data(), k.data(), X.data(), u.data(), nullptr, nullptr, nullptr));
    const int point = problem.AddVariable(Manifold::kEuclidean, VariableRole::kPoint, X.data(), 3);
    problem.SetConstant(point, true);
    problem.AddFactor(std::make_unique<PinholeReprojectionFactor>(pose, intrinsics, point, u, 1.0));
  }
  ASSERT_LT(problem.Objective(), 1e300);
  DogLegOptions options;
  options.settings.stop.function_tolerance = 0.0;
  const Summary summary = SolveDogLeg(options, &problem);
  ASSERT_TRUE(summary.IsSolutionUsable()) << summary.message;
  EXPECT_LT(problem.Objective(), 1e-12);
  const Eigen::Map<const Vector6d> solved(problem.values(pose));
  const Vector6d error = Se3Log(Se3Compose(solved, Se3Inverse(truth)));
  EXPECT_LT(error.head<3>().norm(), 1e-8) << error.transpose();
  EXPECT_LT(error.tail<3>().norm(), 1e-8) << error.transpose();
}

}  // namespace
}  // namespace rise
