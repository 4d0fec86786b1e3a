// SPDX-License-Identifier: BSD-3-Clause
#include "rise/io/synthetic_bal.h"

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <gtest/gtest.h>

#include "rise/core/camera.h"
#include "rise/core/so3.h"
#include "rise/model/problem.h"

namespace rise {
namespace {

bool Identical(const BalProblem& a, const BalProblem& b) {
  if (a.cameras != b.cameras || a.points != b.points || a.observations.size() != b.observations.size()) return false;
  for (size_t i = 0; i < a.observations.size(); ++i) {
    const BalObservation& p = a.observations[i];
    const BalObservation& q = b.observations[i];
    if (p.camera != q.camera || p.point != q.point || p.x != q.x || p.y != q.y) return false;
  }
  return true;
}

TEST(SyntheticBal, DeterministicForASeed) {
  SyntheticBalOptions options;
  options.seed = 42;
  const SyntheticBal a = MakeSyntheticBal(options);
  const SyntheticBal b = MakeSyntheticBal(options);
  EXPECT_TRUE(Identical(a.truth, b.truth));
  EXPECT_TRUE(Identical(a.problem, b.problem));
  options.seed = 43;
  const SyntheticBal c = MakeSyntheticBal(options);
  EXPECT_FALSE(Identical(a.truth, c.truth));
  EXPECT_FALSE(Identical(a.problem, c.problem));
}

TEST(SyntheticBal, CountsAndStructure) {
  SyntheticBalOptions options;
  options.num_cameras = 7;
  options.num_points = 123;
  const SyntheticBal s = MakeSyntheticBal(options);
  EXPECT_EQ(s.truth.num_cameras(), 7);
  EXPECT_EQ(s.truth.num_points(), 123);
  EXPECT_EQ(s.problem.num_cameras(), 7);
  EXPECT_EQ(s.problem.num_points(), 123);
  ASSERT_EQ(s.problem.num_observations(), s.truth.num_observations());
  for (int i = 0; i < s.truth.num_observations(); ++i) {
    EXPECT_EQ(s.truth.observations[i].camera, s.problem.observations[i].camera);
    EXPECT_EQ(s.truth.observations[i].point, s.problem.observations[i].point);
  }
  // Sorted by point, then camera, with no duplicate pairs (like BAL files).
  for (int i = 1; i < s.truth.num_observations(); ++i) {
    const BalObservation& a = s.truth.observations[i - 1];
    const BalObservation& b = s.truth.observations[i];
    EXPECT_TRUE(a.point < b.point || (a.point == b.point && a.camera < b.camera)) << "observation " << i;
  }
  for (int c = 0; c < 7; ++c) {
    EXPECT_EQ(s.truth.camera(c)[6], options.focal_px);
    EXPECT_EQ(s.truth.camera(c)[7], options.k1);
    EXPECT_EQ(s.truth.camera(c)[8], options.k2);
    EXPECT_NEAR(s.problem.camera(c)[6] / options.focal_px, 1.0, 0.05);  // ~1% perturbation.
    EXPECT_EQ(s.problem.camera(c)[7], options.k1);
    const double radius = BalCameraCenter(s.truth.camera(c)).norm();
    EXPECT_GT(radius, 3.9);
    EXPECT_LT(radius, 6.2);
  }
}

TEST(SyntheticBal, TruthReprojectsExactly) {
  const SyntheticBal s = MakeSyntheticBal(SyntheticBalOptions());
  for (const BalObservation& o : s.truth.observations) {
    double u[2];
    ASSERT_TRUE(ProjectBal(s.truth.camera(o.camera), s.truth.point(o.point), u, nullptr, nullptr));
    EXPECT_EQ(u[0], o.x);
    EXPECT_EQ(u[1], o.y);
  }
}

TEST(SyntheticBal, EveryPointSeenTwiceInFrontAndInsideTheImage) {
  for (const double focal : {500.0, 1500.0}) {  // A long focal length drops many candidates.
    SyntheticBalOptions options;
    options.focal_px = focal;
    options.num_points = 300;
    const SyntheticBal s = MakeSyntheticBal(options);
    std::vector<int> views(s.truth.num_points(), 0);
    for (const BalObservation& o : s.truth.observations) {
      ++views[o.point];
      const double* cam = s.truth.camera(o.camera);
      const Eigen::Vector3d P = AngleAxisToRotationMatrix(Eigen::Vector3d(cam[0], cam[1], cam[2])) *
                                    Eigen::Map<const Eigen::Vector3d>(s.truth.point(o.point)) +
                                Eigen::Vector3d(cam[3], cam[4], cam[5]);
      EXPECT_LT(P.z(), 0.0) << "point " << o.point << " behind camera " << o.camera;
      EXPECT_LE(std::abs(o.x), 320.0);
      EXPECT_LE(std::abs(o.y), 240.0);
    }
    for (int p = 0; p < s.truth.num_points(); ++p) EXPECT_GE(views[p], 2) << "point " << p;
  }
}

TEST(SyntheticBal, NoiseOutliersAndPerturbations) {
  SyntheticBalOptions options;
  options.outlier_fraction = 0.1;
  const SyntheticBal s = MakeSyntheticBal(options);
  int outliers = 0;
  double sum_sq = 0.0;
  int inliers = 0;
  for (int i = 0; i < s.truth.num_observations(); ++i) {
    const double dx = s.problem.observations[i].x - s.truth.observations[i].x;
    const double dy = s.problem.observations[i].y - s.truth.observations[i].y;
    const double d = std::hypot(dx, dy);
    if (d > 5.0) {
      ++outliers;
      EXPECT_LT(d, 65.0);
    } else {
      sum_sq += dx * dx + dy * dy;
      ++inliers;
    }
  }
  // Outliers move 10-60 px and noise is 0.5 px: the 5 px split is exact.
  EXPECT_EQ(outliers, static_cast<int>(std::llround(0.1 * s.truth.num_observations())));
  EXPECT_NEAR(std::sqrt(sum_sq / (2.0 * inliers)), options.pixel_noise, 0.1 * options.pixel_noise);

  for (int c = 0; c < s.truth.num_cameras(); ++c) {
    const Eigen::Matrix3d R0 = AngleAxisToRotationMatrix(Eigen::Map<const Eigen::Vector3d>(s.truth.camera(c)));
    const Eigen::Matrix3d R1 = AngleAxisToRotationMatrix(Eigen::Map<const Eigen::Vector3d>(s.problem.camera(c)));
    const double angle = RotationMatrixToAngleAxis(R1 * R0.transpose()).norm();
    EXPECT_NEAR(angle, options.camera_perturbation, 1e-9) << "camera " << c;
  }
  double point_sq = 0.0;
  for (size_t k = 0; k < s.truth.points.size(); ++k) {
    point_sq += std::pow(s.problem.points[k] - s.truth.points[k], 2);
  }
  EXPECT_NEAR(std::sqrt(point_sq / s.truth.points.size()), options.point_perturbation,
              0.15 * options.point_perturbation);
}

TEST(SyntheticBal, ZeroNoiseKeepsObservationsAndPoints) {
  SyntheticBalOptions options;
  options.pixel_noise = 0.0;
  options.outlier_fraction = 0.0;
  options.point_perturbation = 0.0;
  const SyntheticBal s = MakeSyntheticBal(options);
  EXPECT_EQ(s.truth.points, s.problem.points);
  for (int i = 0; i < s.truth.num_observations(); ++i) {
    EXPECT_EQ(s.truth.observations[i].x, s.problem.observations[i].x);
  }
}

TEST(SyntheticBal, ValidateNamesTheField) {
  SyntheticBalOptions options;
  EXPECT_TRUE(options.Validate().ok());
  options.num_cameras = 1;
  EXPECT_NE(options.Validate().message().find("SyntheticBalOptions::num_cameras = 1"), std::string::npos);
  options = SyntheticBalOptions();
  options.outlier_fraction = 1.5;
  EXPECT_NE(options.Validate().message().find("outlier_fraction"), std::string::npos);
  options = SyntheticBalOptions();
  options.focal_px = -1.0;
  EXPECT_EQ(options.Validate().code(), Status::Code::kInvalidArgument);
  // k1 = 1e12 passed the old finiteness check, then the generator drew
  // points forever and aborted: now refused.
  options = SyntheticBalOptions();
  options.k1 = 1e12;
  EXPECT_NE(options.Validate().message().find("must be in [-1, 1]"), std::string::npos) << options.Validate().message();
}

// Every distortion Validate accepts still generates: the corners of the range.
TEST(SyntheticBal, ExtremeAcceptedDistortionsGenerate) {
  for (const double k1 : {-1.0, 1.0}) {
    for (const double k2 : {-1.0, 1.0}) {
      SyntheticBalOptions options;
      options.k1 = k1;
      options.k2 = k2;
      options.focal_px = 1500.0;
      ASSERT_TRUE(options.Validate().ok());
      const SyntheticBal s = MakeSyntheticBal(options);
      EXPECT_EQ(s.truth.num_points(), options.num_points) << k1 << " " << k2;
      for (const BalObservation& o : s.truth.observations) {
        EXPECT_LE(std::abs(o.x), 320.0);
        EXPECT_LE(std::abs(o.y), 240.0);
      }
    }
  }
}

}  // namespace
}  // namespace rise
