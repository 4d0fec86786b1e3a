// SPDX-License-Identifier: BSD-3-Clause
// BAL projection: values against an independent formula (Eigen::AngleAxisd),
// both Jacobian blocks against central differences through the camera's own
// update (left rotation perturbation Exp(dw) * R, additive t, f, k1, k2) on
// 200 seeded random cameras and the named edge cases of STYLE.md 5, the
// undefined case P.z == 0, and the camera centre.
#include "rise/core/camera.h"

#include <cmath>
#include <limits>
#include <random>
#include <sstream>
#include <string>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "rise/core/so3.h"

#include "testing/eigen_helpers.h"
#include "testing/numeric_jacobian.h"

namespace rise {
namespace {

using CameraJacobian = Eigen::Matrix<double, 2, 9, Eigen::RowMajor>;
using PointJacobian = Eigen::Matrix<double, 2, 3, Eigen::RowMajor>;

BalCamera MakeCamera(const Eigen::Vector3d& w, const Eigen::Vector3d& t, double f, double k1, double k2) {
  BalCamera c;
  c << w, t, f, k1, k2;
  return c;
}

// The world point whose camera-frame coordinates are P: X = R^T (P - t).
Eigen::Vector3d WorldPoint(const BalCamera& camera, const Eigen::Vector3d& P) {
  return AngleAxisToRotationMatrix(camera.head<3>()).transpose() * (P - camera.segment<3>(3));
}

// DESIGN.md's formula with an independent rotation (Eigen::AngleAxisd).
Eigen::Vector2d ReferenceProjection(const BalCamera& camera, const Eigen::Vector3d& X) {
  const Eigen::Vector3d w = camera.head<3>();
  const double theta = w.norm();
  const Eigen::Matrix3d R =
      theta > 0.0 ? Eigen::AngleAxisd(theta, w / theta).toRotationMatrix() : Eigen::Matrix3d::Identity();
  const Eigen::Vector3d P = R * X + camera.segment<3>(3);
  const Eigen::Vector2d p = -P.head<2>() / P.z();
  const double r2 = p.squaredNorm();
  return camera[6] * (1.0 + camera[7] * r2 + camera[8] * r2 * r2) * p;
}

Eigen::Vector2d Project(const BalCamera& camera, const Eigen::Vector3d& X) {
  Eigen::Vector2d u;
  EXPECT_TRUE(ProjectBal(camera.data(), X.data(), u.data(), nullptr, nullptr));
  return u;
}

// Steps: `step` radians for the rotation, step * max(1, |x_k|) for the additive
// parameters, so that f ~ 1e4 and k2 ~ 1e-13 are both perturbed sensibly.
double StepFor(double x, double step) { return step * std::max(1.0, std::abs(x)); }

CameraJacobian NumericCameraJacobian(const BalCamera& camera, const Eigen::Vector3d& X, double step) {
  CameraJacobian J;
  for (int k = 0; k < kBalCameraDim; ++k) {
    BalCamera plus = camera, minus = camera;
    double h;
    if (k < 3) {
      h = step;
      const Eigen::Vector3d e = h * Eigen::Vector3d::Unit(k);
      plus.head<3>() = LeftPlus(camera.head<3>(), e);
      minus.head<3>() = LeftPlus(camera.head<3>(), -e);
    } else {
      h = StepFor(camera[k], step);
      plus[k] += h;
      minus[k] -= h;
    }
    J.col(k) = (Project(plus, X) - Project(minus, X)) / (2.0 * h);
  }
  return J;
}

PointJacobian NumericPointJacobian(const BalCamera& camera, const Eigen::Vector3d& X, double step) {
  PointJacobian J;
  for (int k = 0; k < kPointDim; ++k) {
    const double h = StepFor(X[k], step);
    J.col(k) = (Project(camera, X + h * Eigen::Vector3d::Unit(k)) - Project(camera, X - h * Eigen::Vector3d::Unit(k))) /
               (2.0 * h);
  }
  return J;
}

// Value against the reference, then both Jacobian blocks against central
// differences. The absolute floor is in pixels per unit: central differences
// lose ~eps |u| / h, and |u| <= f |p| (1 + ...) is a few f at most.
::testing::AssertionResult ProjectionChecks(const BalCamera& camera,
                                            const Eigen::Vector3d& X,
                                            double step = 1e-6,
                                            double rel_tol = 1e-6) {
  Eigen::Vector2d u;
  CameraJacobian J_cam;
  PointJacobian J_point;
  if (!ProjectBal(camera.data(), X.data(), u.data(), J_cam.data(), J_point.data())) {
    return ::testing::AssertionFailure() << "ProjectBal returned false";
  }
  const Eigen::Vector2d u_ref = ReferenceProjection(camera, X);
  // Relative to |u|; the angle-axis conversions differ by a few ulp.
  const ::testing::AssertionResult value = testing::MatricesNear(u, u_ref, 1e-13, 1e-13, "pixel vs reference");
  if (!value) return value;
  const double abs_tol = 1e-9 * (1.0 + std::abs(camera[6])) + 1e-14 * u.norm() / step;
  const ::testing::AssertionResult cam =
      testing::MatricesNear(J_cam, NumericCameraJacobian(camera, X, step), rel_tol, abs_tol, "dpixel_dcamera");
  if (!cam) return cam;
  return testing::MatricesNear(J_point, NumericPointJacobian(camera, X, step), rel_tol, abs_tol, "dpixel_dpoint");
}

std::string Describe(const BalCamera& camera, const Eigen::Vector3d& X) {
  std::ostringstream os;
  os.precision(17);
  os << "camera [" << camera.transpose() << "], point [" << X.transpose() << "]";
  return os.str();
}

using testing::RandomUnit;

TEST(CameraTest, RandomCamerasAndPointsMatchReferenceAndCentralDifferences) {
  std::mt19937 rng(20240601);
  std::uniform_real_distribution<double> angle(0.0, 3.14), focal(300.0, 1500.0), k1(-0.3, 0.3), k2(-0.05, 0.05),
      depth(1.0, 20.0), image(-0.6, 0.6);
  std::normal_distribution<double> normal(0.0, 2.0);
  for (int i = 0; i < 200; ++i) {
    const BalCamera camera = MakeCamera(angle(rng) * RandomUnit(&rng),
                                        Eigen::Vector3d(normal(rng), normal(rng), normal(rng)),
                                        focal(rng),
                                        k1(rng),
                                        k2(rng));
    // In front of the camera (P.z < 0 for BAL), inside a wide field of view.
    const double z = -depth(rng);
    const Eigen::Vector3d X = WorldPoint(camera, Eigen::Vector3d(-z * image(rng), -z * image(rng), z));
    EXPECT_TRUE(ProjectionChecks(camera, X)) << "case " << i << ": " << Describe(camera, X);
  }
}

TEST(CameraTest, RotationAngleBelowSmallAngleThreshold) {
  std::mt19937 rng(1);
  for (double theta : {0.0, 1e-300, 1e-12, 1e-9, 5e-9}) {
    const BalCamera camera = MakeCamera(theta * RandomUnit(&rng), Eigen::Vector3d(0.1, -0.2, -0.3), 800.0, -0.1, 0.02);
    const Eigen::Vector3d X = WorldPoint(camera, Eigen::Vector3d(0.7, -0.4, -3.0));
    EXPECT_TRUE(ProjectionChecks(camera, X)) << "theta " << theta << ": " << Describe(camera, X);
  }
}

TEST(CameraTest, PointNearTheOpticalAxis) {
  const BalCamera camera =
      MakeCamera(Eigen::Vector3d(0.2, -0.5, 0.1), Eigen::Vector3d(0.3, 0.1, -1.0), 600.0, -0.2, 0.05);
  for (double offset : {0.0, 1e-12, 1e-9, 1e-6}) {
    const Eigen::Vector3d X = WorldPoint(camera, Eigen::Vector3d(offset, -2.0 * offset, -4.0));
    EXPECT_TRUE(ProjectionChecks(camera, X)) << "offset " << offset << ": " << Describe(camera, X);
  }
}

TEST(CameraTest, StrongDistortion) {
  const BalCamera camera =
      MakeCamera(Eigen::Vector3d(-0.4, 0.3, 0.9), Eigen::Vector3d(1.0, -0.5, 0.2), 700.0, 0.3, 0.1);
  for (double radius : {0.2, 0.4, 0.6, 0.7, 0.8}) {
    for (double phi : {0.3, 2.0, 4.5}) {
      const double z = -2.5;
      const Eigen::Vector3d P(-z * radius * std::cos(phi), -z * radius * std::sin(phi), z);
      const Eigen::Vector3d X = WorldPoint(camera, P);
      EXPECT_TRUE(ProjectionChecks(camera, X)) << "radius " << radius << ": " << Describe(camera, X);
    }
  }
}

TEST(CameraTest, PointNearTheCamera) {
  const BalCamera camera =
      MakeCamera(Eigen::Vector3d(0.1, 0.2, -0.3), Eigen::Vector3d(0.5, 0.4, -0.2), 900.0, -0.15, 0.01);
  for (double z : {-1e-2, -3e-2}) {
    const Eigen::Vector3d X = WorldPoint(camera, Eigen::Vector3d(-0.3 * z, 0.2 * z, z));
    // |P.z| ~ 1e-2: a step of 1e-7 keeps the (h / |P.z|)^2 truncation near 1e-10.
    EXPECT_TRUE(ProjectionChecks(camera, X, /*step=*/1e-7, /*rel_tol=*/1e-6)) << Describe(camera, X);
  }
}

TEST(CameraTest, LargeFocalWithTinyDistortionAsInTrafalgar) {
  const BalCamera camera =
      MakeCamera(Eigen::Vector3d(0.01, -1.2, 0.05), Eigen::Vector3d(-2.0, 0.3, -8.0), 1.2e4, -3e-7, 1e-13);
  std::mt19937 rng(2);
  std::uniform_real_distribution<double> image(-0.05, 0.05);  // A narrow field of view at f = 1.2e4.
  for (int i = 0; i < 20; ++i) {
    const double z = -30.0 - i;
    const Eigen::Vector3d X = WorldPoint(camera, Eigen::Vector3d(-z * image(rng), -z * image(rng), z));
    EXPECT_TRUE(ProjectionChecks(camera, X)) << Describe(camera, X);
  }
}

TEST(CameraTest, PointBehindTheCameraIsStillProjected) {
  const BalCamera camera =
      MakeCamera(Eigen::Vector3d(0.3, 0.1, -0.2), Eigen::Vector3d(0.0, 0.5, 1.0), 500.0, -0.1, 0.01);
  const Eigen::Vector3d P(0.5, 0.3, 2.0);  // P.z > 0: behind a camera looking down -z.
  const Eigen::Vector3d X = WorldPoint(camera, P);
  EXPECT_TRUE(ProjectionChecks(camera, X)) << Describe(camera, X);
  // BAL's p = -P.xy / P.z is invariant under P -> -P: the mirrored point in
  // front lands on the same pixel.
  const Eigen::Vector3d X_mirror = WorldPoint(camera, -P);
  EXPECT_LT((Project(camera, X) - Project(camera, X_mirror)).norm(), 1e-10 * Project(camera, X).norm());
}

TEST(CameraTest, PointOnTheCameraPlaneIsUndefinedAndLeavesOutputsUntouched) {
  // w = 0 gives R = I exactly, so P = X + t is exact and P.z takes the value below.
  struct Case {
    double t_z, X_z;
  };
  for (const Case& c : {Case{5.0, -5.0}, Case{0.0, 0.0}, Case{0.0, -0.0}, Case{0.0, 1e-301}, Case{0.0, -1e-310}}) {
    const BalCamera camera = MakeCamera(Eigen::Vector3d::Zero(), Eigen::Vector3d(0.5, -1.0, c.t_z), 800.0, -0.1, 0.01);
    const Eigen::Vector3d X(1.0, 2.0, c.X_z);
    const double sentinel = 12345.0;
    Eigen::Vector2d u = Eigen::Vector2d::Constant(sentinel);
    CameraJacobian J_cam = CameraJacobian::Constant(sentinel);
    PointJacobian J_point = PointJacobian::Constant(sentinel);
    EXPECT_FALSE(ProjectBal(camera.data(), X.data(), u.data(), J_cam.data(), J_point.data()))
        << "P.z " << c.t_z + c.X_z;
    EXPECT_FALSE(ProjectBal(camera.data(), X.data(), u.data(), nullptr, nullptr)) << "P.z " << c.t_z + c.X_z;
    EXPECT_EQ(u, Eigen::Vector2d::Constant(sentinel));
    EXPECT_EQ(J_cam, CameraJacobian::Constant(sentinel));
    EXPECT_EQ(J_point, PointJacobian::Constant(sentinel));
  }
}

TEST(CameraTest, JacobianPointersAreIndependent) {
  const BalCamera camera =
      MakeCamera(Eigen::Vector3d(0.3, -0.7, 1.1), Eigen::Vector3d(0.2, 0.1, -2.0), 650.0, -0.12, 0.03);
  const Eigen::Vector3d X = WorldPoint(camera, Eigen::Vector3d(0.4, -0.9, -3.0));
  Eigen::Vector2d u_none, u_cam, u_point, u_both;
  CameraJacobian J_cam_only, J_cam_both;
  PointJacobian J_point_only, J_point_both;
  ASSERT_TRUE(ProjectBal(camera.data(), X.data(), u_none.data(), nullptr, nullptr));
  ASSERT_TRUE(ProjectBal(camera.data(), X.data(), u_cam.data(), J_cam_only.data(), nullptr));
  ASSERT_TRUE(ProjectBal(camera.data(), X.data(), u_point.data(), nullptr, J_point_only.data()));
  ASSERT_TRUE(ProjectBal(camera.data(), X.data(), u_both.data(), J_cam_both.data(), J_point_both.data()));
  EXPECT_EQ(u_none, u_both);
  EXPECT_EQ(u_cam, u_both);
  EXPECT_EQ(u_point, u_both);
  EXPECT_EQ(J_cam_only, J_cam_both);
  EXPECT_EQ(J_point_only, J_point_both);
}

TEST(CameraTest, CameraCentreMapsToTheCameraFrameOrigin) {
  std::mt19937 rng(3);
  std::normal_distribution<double> normal(0.0, 3.0);
  std::uniform_real_distribution<double> angle(0.0, 3.14);
  for (int i = 0; i < 50; ++i) {
    const BalCamera camera = MakeCamera(
        angle(rng) * RandomUnit(&rng), Eigen::Vector3d(normal(rng), normal(rng), normal(rng)), 500.0, -0.1, 0.01);
    const Eigen::Vector3d c = BalCameraCenter(camera.data());
    const Eigen::Vector3d t = camera.segment<3>(3);
    // P = R c + t = 0, to a few ulp of |t|.
    EXPECT_LE((AngleAxisToRotationMatrix(camera.head<3>()) * c + t).norm(), 1e-15 * (1.0 + 4.0 * t.norm()));
    EXPECT_NEAR(c.norm(), t.norm(), 1e-14 * (1.0 + t.norm()));
    // Every point on a ray through c projects to the same pixel (P scales by lambda).
    const Eigen::Vector3d X = WorldPoint(camera, Eigen::Vector3d(0.3, -0.2, -2.0));
    const Eigen::Vector2d u = Project(camera, X);
    for (double lambda : {0.25, 3.0, 40.0}) {
      EXPECT_LT((Project(camera, c + lambda * (X - c)) - u).norm(), 1e-10 * u.norm()) << "lambda " << lambda;
    }
  }
  // With R = I the centre is exactly -t and P = 0 there: projection undefined.
  const BalCamera camera = MakeCamera(Eigen::Vector3d::Zero(), Eigen::Vector3d(1.5, -2.0, 4.0), 500.0, 0.0, 0.0);
  const Eigen::Vector3d c = BalCameraCenter(camera.data());
  EXPECT_EQ(c, Eigen::Vector3d(-1.5, 2.0, -4.0));
  Eigen::Vector2d u;
  EXPECT_FALSE(ProjectBal(camera.data(), c.data(), u.data(), nullptr, nullptr));
}

}  // namespace
}  // namespace rise
