// SPDX-License-Identifier: BSD-3-Clause
// ReadPoseGraph: small inline files of each format (TORO/iSAM EDGE3/VERTEX3,
// g2o SE3:QUAT), the information conventions and their conversion to rise's
// (rotation, translation) order, odometry chaining, every error with its line
// number, AddPoseGraphToProblem, and the real posegraph/ files when present
// (counts and the chi2/dof of sphere2500 at its ground truth).
#include "rise/io/pose_graph.h"

#include <cmath>
#include <fstream>
#include <iostream>
#include <string>
#include <utility>
#include <vector>
#include <unistd.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "rise/core/se3.h"
#include "rise/core/so3.h"
#include "rise/model/problem.h"
#include "rise/model/se3_factors.h"

#include "testing/datasets.h"
#include "testing/eigen_helpers.h"

namespace rise {
namespace {

namespace fs = std::filesystem;

constexpr char kIdentityInfo[] = "1 0 0 0 0 0 1 0 0 0 0 1 0 0 0 1 0 0 1 0 1";
constexpr char kSphereSqrtInfo[] = "10 0 0 0 0 0 10 0 0 0 0 10 0 0 0 100 0 0 100 0 25";

Vector6d ToVector(const std::array<double, 6>& a) { return Eigen::Map<const Vector6d>(a.data()); }

using testing::MaxAbs;

// A fresh folder under the system temp dir, removed with everything in it.
class PoseGraphTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = fs::temp_directory_path() / ("rise_pose_graph_test_" + std::to_string(::getpid()) + "_" + info->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }

  fs::path Write(const std::string& name, const std::string& text) {
    const fs::path path = dir_ / name;
    std::ofstream(path) << text;
    return path;
  }

  // The error message of reading `text`, which must fail with a ParseError.
  std::string ErrorOf(const std::string& text, InformationConvention convention = InformationConvention::kAuto) {
    const fs::path path = Write("bad.txt", text);
    const Result<PoseGraph> graph = ReadPoseGraph(path, convention);
    EXPECT_FALSE(graph.ok());
    if (graph.ok()) return "";
    EXPECT_EQ(graph.status().code(), Status::Code::kParseError) << graph.status().message();
    const std::string& message = graph.status().message();
    EXPECT_EQ(message.rfind(path.string() + ":", 0), 0u) << message;
    return message.substr(path.string().size());
  }

  fs::path dir_;
};

TEST_F(PoseGraphTest, ReadsEdge3WithoutVerticesAndChainsOdometry) {
  const std::string text = std::string("EDGE3 0 1 1 0 0 0 0 0.5 ") + kSphereSqrtInfo + "\n" +
                           "EDGE3 1 2 1 0.5 -0.2 0.1 -0.2 0.3 " + kSphereSqrtInfo + "\n" +
                           "\n# a comment\n"
                           "EDGE3 2 0 -1 0 0 0 0 -0.5 " +
                           kSphereSqrtInfo + "\n";
  const Result<PoseGraph> graph = ReadPoseGraph(Write("g.txt", text));
  ASSERT_TRUE(graph.ok()) << graph.status().message();
  EXPECT_FALSE(graph->has_initial_poses);
  ASSERT_EQ(graph->num_poses(), 3);
  ASSERT_EQ(graph->num_edges(), 3);
  EXPECT_EQ(graph->edges[2].i, 2);
  EXPECT_EQ(graph->edges[2].j, 0);
  // Measurement 1: R = Rz(0.3) Ry(-0.2) Rx(0.1), t = (1, 0.5, -0.2).
  const Vector6d m = ToVector(graph->edges[1].measurement);
  EXPECT_LT(MaxAbs(AngleAxisToRotationMatrix(m.head<3>()) - RollPitchYawToRotationMatrix(0.1, -0.2, 0.3)), 1e-15);
  EXPECT_EQ(m.tail<3>(), Eigen::Vector3d(1.0, 0.5, -0.2));
  // Chained: T_0 = I, T_1 = T_01, T_2 = T_01 T_12.
  EXPECT_EQ(ToVector(graph->poses[0]), Vector6d::Zero());
  EXPECT_LT(MaxAbs(ToVector(graph->poses[1]) - ToVector(graph->edges[0].measurement)), 1e-15);
  const Vector6d T_2 = Se3Compose(ToVector(graph->edges[0].measurement), m);
  EXPECT_LT(MaxAbs(Se3ToMatrix(ToVector(graph->poses[2])) - Se3ToMatrix(T_2)), 1e-15);
  // Square root (x y z roll pitch yaw) = diag(10 10 10 100 100 25), reordered rotation first.
  Matrix6d expected = Matrix6d::Zero();
  expected.diagonal() << 100, 100, 25, 10, 10, 10;
  EXPECT_LT(MaxAbs(graph->edges[0].sqrt_information - expected), 1e-12);
}

TEST_F(PoseGraphTest, InformationConventionsAndReordering) {
  // A full upper-triangular matrix M in file order (x y z roll pitch yaw).
  Matrix6d M = Matrix6d::Zero();
  std::string entries;
  for (int r = 0; r < 6; ++r) {
    for (int c = r; c < 6; ++c) {
      M(r, c) = r == c ? 3.0 + r : 0.1 * (r + 1) - 0.05 * c;
      entries += std::to_string(M(r, c)) + " ";
    }
  }
  const fs::path path = Write("g.txt", "EDGE3 0 1 1 2 3 0.1 0.2 0.3 " + entries + "\n");
  // rise order = file order permuted: P e_file = e_rise.
  Eigen::Matrix<double, 6, 6> P = Eigen::Matrix<double, 6, 6>::Zero();
  const int file_index[6] = {3, 4, 5, 0, 1, 2};
  for (int r = 0; r < 6; ++r) P(r, file_index[r]) = 1.0;
  for (InformationConvention convention :
       {InformationConvention::kAuto, InformationConvention::kSquareRoot, InformationConvention::kInformation}) {
    const Result<PoseGraph> graph = ReadPoseGraph(path, convention);
    ASSERT_TRUE(graph.ok()) << graph.status().message();
    const Matrix6d lambda_file = convention == InformationConvention::kInformation
                                     ? Matrix6d(M.selfadjointView<Eigen::Upper>())
                                     : Matrix6d(M.transpose() * M);
    const Matrix6d& S = graph->edges[0].sqrt_information;
    EXPECT_LT(MaxAbs(S.transpose() * S - P * lambda_file * P.transpose()), 1e-12 * MaxAbs(lambda_file));
    EXPECT_TRUE(S.isUpperTriangular(0.0));
    EXPECT_GT(S.diagonal().minCoeff(), 0.0);
  }
}

TEST_F(PoseGraphTest, ReadsVertex3AndEdge3WithoutInformation) {
  const Result<PoseGraph> graph = ReadPoseGraph(Write("g.graph",
                                                      "VERTEX3 0 0 0 0 0 0 0\n"
                                                      "VERTEX3 1 1 2 3 0.1 0.2 -0.3\n"
                                                      "EDGE3 0 1 1 2 3 0.1 0.2 -0.3\n"
                                                      "VERTEX3 2 1 2 3 0 0 3.0\n"
                                                      "EDGE3 1 2 0 0 0 0 0 0\n"));
  ASSERT_TRUE(graph.ok()) << graph.status().message();
  EXPECT_TRUE(graph->has_initial_poses);
  ASSERT_EQ(graph->num_poses(), 3);
  ASSERT_EQ(graph->num_edges(), 2);
  const Vector6d T_1 = ToVector(graph->poses[1]);
  EXPECT_LT(MaxAbs(AngleAxisToRotationMatrix(T_1.head<3>()) - RollPitchYawToRotationMatrix(0.1, 0.2, -0.3)), 1e-15);
  EXPECT_EQ(T_1.tail<3>(), Eigen::Vector3d(1, 2, 3));
  // No matrix on the line: unit information.
  EXPECT_EQ(graph->edges[0].sqrt_information, Matrix6d::Identity());
}

TEST_F(PoseGraphTest, ReadsG2oQuaternionFiles) {
  const Eigen::Quaterniond q = Eigen::Quaterniond(Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, -2, 0.5).normalized()));
  const std::string quat =
      std::to_string(q.x()) + " " + std::to_string(q.y()) + " " + std::to_string(q.z()) + " " + std::to_string(q.w());
  const std::string info = "100 0 0 0 0 0   100 0 0 0 0  100 0 0 0  400 0 0  400 0  400";
  const std::string text =
      "VERTEX_SE3:QUAT 0 0 0 0 0 0 0 1 \n"
      "VERTEX_SE3:QUAT 1 1   2 3 " +
      quat +
      "   \n"
      "EDGE_SE3:QUAT 0 1 1 2 3 " +
      quat + " " + info + " \r\n";
  const Result<PoseGraph> graph = ReadPoseGraph(Write("g.g2o", text));
  ASSERT_TRUE(graph.ok()) << graph.status().message();
  EXPECT_TRUE(graph->has_initial_poses);
  ASSERT_EQ(graph->num_poses(), 2);
  const Vector6d T_1 = ToVector(graph->poses[1]);
  EXPECT_LT(MaxAbs(AngleAxisToRotationMatrix(T_1.head<3>()) - q.toRotationMatrix()), 1e-6);
  // Information 400 on qvec is 100 on the angle (qvec = phi / 2): S = 10 I.
  EXPECT_LT(MaxAbs(graph->edges[0].sqrt_information - 10.0 * Matrix6d::Identity()), 1e-12);
  // Edges only: chained, as for EDGE3.
  const Result<PoseGraph> chained =
      ReadPoseGraph(Write("e.g2o", "EDGE_SE3:QUAT 0 1 1 2 3 " + quat + " " + info + "\n"));
  ASSERT_TRUE(chained.ok()) << chained.status().message();
  EXPECT_FALSE(chained->has_initial_poses);
  EXPECT_LT(MaxAbs(ToVector(chained->poses[1]) - T_1), 1e-15);
}

TEST_F(PoseGraphTest, G2oInformationGivesTheSameChi2AsG2oForSmallErrors) {
  // A full information matrix in g2o's (t, qvec) order.
  Matrix6d A = Matrix6d::Zero();
  for (int r = 0; r < 6; ++r) {
    for (int c = 0; c < 6; ++c) A(r, c) = std::sin(1.0 + r + 7.0 * c);
  }
  const Matrix6d lambda_g2o = A.transpose() * A + 5.0 * Matrix6d::Identity();
  std::string entries;
  for (int r = 0; r < 6; ++r) {
    for (int c = r; c < 6; ++c) {
      char buf[64];
      std::snprintf(buf, sizeof(buf), "%.17g ", lambda_g2o(r, c));
      entries += buf;
    }
  }
  const Result<PoseGraph> graph = ReadPoseGraph(Write("g.g2o", "EDGE_SE3:QUAT 0 1 0 0 0 0 0 0 1 " + entries + "\n"));
  ASSERT_TRUE(graph.ok()) << graph.status().message();
  const Matrix6d& S = graph->edges[0].sqrt_information;
  // E = Exp(xi) small: g2o's error (t, qvec) and rise's S Log(E) agree to first order.
  Vector6d xi;
  xi << 1e-4, -2e-4, 3e-4, 2e-4, 1e-4, -1e-4;
  const Vector6d E = Se3Exp(xi);
  Vector6d e_g2o;
  e_g2o << E.tail<3>(), AngleAxisToQuaternion(E.head<3>()).vec();
  const double chi2_g2o = e_g2o.dot(lambda_g2o * e_g2o);
  const double chi2_rise = (S * Se3Log(E)).squaredNorm();
  EXPECT_NEAR(chi2_rise / chi2_g2o, 1.0, 1e-3);
}

TEST_F(PoseGraphTest, ErrorsNameTheLineAndWhatWasExpected) {
  const std::string edge = std::string("EDGE3 0 1 1 0 0 0 0 0 ") + kSphereSqrtInfo + "\n";
  EXPECT_NE(ErrorOf("").find(":1: expected VERTEX3, EDGE3"), std::string::npos) << ErrorOf("");
  EXPECT_NE(ErrorOf("\n  \n").find("found none"), std::string::npos);
  EXPECT_NE(ErrorOf(edge + "EDGE2 0 1 1 0 0\n")
                .find(":2: expected a VERTEX3, EDGE3, VERTEX_SE3:QUAT or "
                      "EDGE_SE3:QUAT line, found tag 'EDGE2'"),
            std::string::npos);
  EXPECT_NE(ErrorOf(edge + "EDGE3 1 2 1 0 0 0 0 0 1 2\n").find(":2: EDGE3: expected 8 or 29 numbers"),
            std::string::npos);
  EXPECT_NE(ErrorOf(edge + "EDGE3 1 2 1 0 zero 0 0 0\n")
                .find(":2: EDGE3 field 5 (z): expected a finite number, "
                      "found 'zero'"),
            std::string::npos);
  EXPECT_NE(ErrorOf(edge + "EDGE3 1 2 1 0 0 0 nan 0\n").find(":2: EDGE3 field 7 (pitch): expected a finite number"),
            std::string::npos);
  EXPECT_NE(ErrorOf(edge + "EDGE3 1 2 1 0 0 0 0 1e999\n")
                .find(":2: EDGE3 field 8 (yaw): expected a finite number, found '1e999'"),
            std::string::npos);
  EXPECT_NE(ErrorOf(edge + "EDGE3 -1 2 1 0 0 0 0 0\n").find(":2: EDGE3 field 1 (i): expected a non-negative integer"),
            std::string::npos);
  EXPECT_NE(ErrorOf(edge + "EDGE3 1.5 2 1 0 0 0 0 0\n").find(":2: EDGE3 field 1 (i)"), std::string::npos);
  EXPECT_NE(ErrorOf(edge + "EDGE3 2 2 1 0 0 0 0 0\n").find(":2: EDGE3: expected two different poses"),
            std::string::npos);
  EXPECT_NE(ErrorOf("VERTEX3 0 0 0 0 0 0 0\nVERTEX3 2 0 0 0 0 0 0\n").find(":2: VERTEX3: expected vertex id 1"),
            std::string::npos);
  EXPECT_NE(ErrorOf("VERTEX3 0 0 0 0 0 0 0\nVERTEX3 0 0 0 0 0 0 0\n").find("found 0 (a duplicate)"), std::string::npos);
  EXPECT_NE(ErrorOf("VERTEX3 0 0 0 0 0 0 0\nVERTEX3 1 0 0 0 0 0\n").find(":2: VERTEX3: expected 7 numbers"),
            std::string::npos);
  // An edge to a pose that never appears: with vertices, and in an odometry chain.
  EXPECT_NE(ErrorOf("VERTEX3 0 0 0 0 0 0 0\nVERTEX3 1 0 0 0 0 0 0\n" + edge + "EDGE3 1 5 1 0 0 0 0 0\n")
                .find(":4: edge 1 -> 5: expected poses among the 2 vertices, found pose 5, which never appears"),
            std::string::npos);
  EXPECT_NE(ErrorOf(edge + "EDGE3 0 3 1 0 0 0 0 0\n")
                .find(":2: edge 0 -> 3: without vertex lines poses are chained from odometry; expected an edge "
                      "between poses 1 and 2"),
            std::string::npos);
  EXPECT_NE(ErrorOf(edge + "EDGE3 0 2000000000 1 0 0 0 0 0\n").find(":2: edge 0 -> 2000000000"), std::string::npos);
  // Not positive definite: a zero on the square root's diagonal, an indefinite information.
  EXPECT_NE(ErrorOf(edge + "EDGE3 1 2 1 0 0 0 0 0 10 0 0 0 0 0 10 0 0 0 0 0 0 0 0 100 0 0 100 0 25\n")
                .find(":2: EDGE3: expected a positive-definite"),
            std::string::npos);
  EXPECT_NE(
      ErrorOf("EDGE3 0 1 1 0 0 0 0 0 1 2 0 0 0 0 1 0 0 0 0 1 0 0 0 1 0 0 1 0 1\n", InformationConvention::kInformation)
          .find(":1: EDGE3: expected a positive-definite information matrix"),
      std::string::npos);
  // g2o: field count, a quaternion that is not unit.
  EXPECT_NE(ErrorOf("EDGE_SE3:QUAT 0 1 0 0 0 0 0 0 1\n").find(":1: EDGE_SE3:QUAT: expected 30 numbers"),
            std::string::npos);
  EXPECT_NE(ErrorOf("VERTEX_SE3:QUAT 0 0 0 0 0 0 0 0\n").find(":1: VERTEX_SE3:QUAT: expected a unit quaternion"),
            std::string::npos);
  // A file that cannot be opened is an I/O error.
  const Result<PoseGraph> missing = ReadPoseGraph(dir_ / "missing.g2o");
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.status().code(), Status::Code::kIoError);
}

TEST_F(PoseGraphTest, AddPoseGraphToProblemAddsPosesAndBetweenFactors) {
  const std::string text = std::string("EDGE3 0 1 1 0 0 0 0 0.5 ") + kIdentityInfo + "\n" +
                           "EDGE3 1 2 1 0.5 -0.2 0.1 -0.2 0.3 " + kIdentityInfo + "\n" + "EDGE3 0 2 1.5 1 0 0 0 0.6 " +
                           kIdentityInfo + "\n";
  const Result<PoseGraph> graph = ReadPoseGraph(Write("g.txt", text));
  ASSERT_TRUE(graph.ok()) << graph.status().message();
  Problem problem;
  const PoseGraphIds ids = AddPoseGraphToProblem(*graph, RobustKernel(), &problem);
  ASSERT_EQ(ids.poses.size(), 3u);
  ASSERT_EQ(ids.factors.size(), 3u);
  EXPECT_EQ(problem.num_variables(), 3);
  EXPECT_EQ(problem.num_factors(), 3);
  for (int v : ids.poses) {
    EXPECT_EQ(problem.manifold(v), Manifold::kSe3);
    EXPECT_EQ(problem.role(v), VariableRole::kPose);
  }
  EXPECT_EQ(problem.factor(ids.factors[2]).variables(), (std::vector<int>{ids.poses[0], ids.poses[2]}));
  // The chained poses satisfy the odometry exactly; only the loop closure has a residual.
  Vector6d r;
  ASSERT_TRUE(problem.Linearize(ids.factors[0], r.data(), nullptr));
  EXPECT_LT(r.norm(), 1e-14);
  ASSERT_TRUE(problem.Linearize(ids.factors[1], r.data(), nullptr));
  EXPECT_LT(r.norm(), 1e-14);
  ASSERT_TRUE(problem.Linearize(ids.factors[2], r.data(), nullptr));
  EXPECT_GT(r.norm(), 0.1);
}

// ------------------------------------------------------------- real files

TEST(PoseGraphRealDataTest, Sphere2500HasNoVerticesAndIsChained) {
  for (const char* name : {"posegraph/sphere2500.txt", "posegraph/sphere2500_groundtruth.txt"}) {
    RISE_REQUIRE_DATASET(path, name);
    const Result<PoseGraph> graph = ReadPoseGraph(path);
    ASSERT_TRUE(graph.ok()) << graph.status().message();
    EXPECT_EQ(graph->num_poses(), 2500) << name;
    EXPECT_EQ(graph->num_edges(), 4949) << name;
    EXPECT_FALSE(graph->has_initial_poses) << name;
  }
}

TEST(PoseGraphRealDataTest, G2oFilesParseWithTheirCounts) {
  struct Expected {
    const char* name;
    int poses;
    int edges;
  };
  for (const Expected& e : {Expected{"posegraph/parking-garage.g2o", 1661, 6275},
                            Expected{"posegraph/sphere_bignoise_vertex3.g2o", 2200, 8647},
                            Expected{"posegraph/torus3D.g2o", 5000, 9048}}) {
    RISE_REQUIRE_DATASET(path, e.name);
    const Result<PoseGraph> graph = ReadPoseGraph(path);
    ASSERT_TRUE(graph.ok()) << graph.status().message();
    EXPECT_EQ(graph->num_poses(), e.poses) << e.name;
    EXPECT_EQ(graph->num_edges(), e.edges) << e.name;
    EXPECT_TRUE(graph->has_initial_poses) << e.name;
  }
}

// cubicle.g2o's 5750 vertices and 16869 edges are all well formed, but 5021 of
// its information matrices are indefinite (line 5753: eigenvalues down to
// -1.6e5, a 10 on the z diagonal beside 8.4e4 z-qx coupling). The reader
// rejects them, as it must for any non-positive-definite information.
TEST(PoseGraphComponentsTest, PartsAreOrderedByTheirFirstPoseAndNamed) {
  PoseGraph graph;
  graph.poses.resize(7);
  for (const auto& [i, j] : std::vector<std::pair<int, int>>{{0, 1}, {1, 2}, {3, 5}, {5, 4}}) {
    PoseGraph::Edge e;
    e.i = i;
    e.j = j;
    graph.edges.push_back(e);
  }
  const std::vector<std::vector<int>> parts = PoseGraphComponents(graph);
  ASSERT_EQ(parts.size(), 3u);
  EXPECT_EQ(parts[0], (std::vector<int>{0, 1, 2}));
  EXPECT_EQ(parts[1], (std::vector<int>{3, 4, 5}));
  EXPECT_EQ(parts[2], (std::vector<int>{6}));
  EXPECT_EQ(DescribeComponents(parts), "3 parts: poses 0-2 (3 poses), poses 3-5 (3), pose 6 (1)");
  graph.edges.pop_back();
  graph.edges[2].j = 6;  // {3, 6} and {4}, {5}: a part that is not one run of ids
  EXPECT_EQ(DescribeComponents(PoseGraphComponents(graph)),
            "4 parts: poses 0-2 (3 poses), pose 3 and 1 others (2), pose 4 (1), pose 5 (1)");
}

TEST(PoseGraphRealDataTest, CubicleIsRejectedForItsIndefiniteInformation) {
  RISE_REQUIRE_DATASET(path, "posegraph/cubicle.g2o");
  const Result<PoseGraph> graph = ReadPoseGraph(path);
  ASSERT_FALSE(graph.ok());
  EXPECT_NE(graph.status().message().find("cubicle.g2o:5753: EDGE_SE3:QUAT: expected a positive-definite"),
            std::string::npos)
      << graph.status().message();
  // Read as square roots (not g2o's convention) every matrix is usable: the
  // rest of the file parses with the documented counts.
  const Result<PoseGraph> as_sqrt = ReadPoseGraph(path, InformationConvention::kSquareRoot);
  ASSERT_TRUE(as_sqrt.ok()) << as_sqrt.status().message();
  EXPECT_EQ(as_sqrt->num_poses(), 5750);
  EXPECT_EQ(as_sqrt->num_edges(), 16869);
}

TEST(PoseGraphRealDataTest, SphereSmallnoiseGraphParses) {
  RISE_REQUIRE_DATASET(path, "posegraph/sphere_smallnoise.graph");
  const Result<PoseGraph> graph = ReadPoseGraph(path);
  ASSERT_TRUE(graph.ok()) << graph.status().message();
  EXPECT_EQ(graph->num_poses(), 2200);
  EXPECT_EQ(graph->num_edges(), 8647);
  EXPECT_TRUE(graph->has_initial_poses);
}

// chi2/dof of the noisy sphere2500 edges at the ground-truth poses (chained
// from the noise-free edges): ~1 when the 21 numbers are read as the square
// root information (the iSAM reading), far below 1 when read as information.
double Sphere2500Chi2PerDof(const fs::path& truth_path, const fs::path& noisy_path, InformationConvention convention) {
  const Result<PoseGraph> truth = ReadPoseGraph(truth_path);
  const Result<PoseGraph> noisy = ReadPoseGraph(noisy_path, convention);
  EXPECT_TRUE(truth.ok() && noisy.ok());
  if (!truth.ok() || !noisy.ok()) return 0.0;
  PoseGraph graph = *noisy;
  graph.poses = truth->poses;
  Problem problem;
  AddPoseGraphToProblem(graph, RobustKernel(), &problem);
  return problem.Objective() / (6.0 * graph.num_edges());
}

TEST(PoseGraphRealDataTest, Sphere2500Chi2AtGroundTruthIsAboutOneUnderTheSquareRootReading) {
  RISE_REQUIRE_DATASET(truth, "posegraph/sphere2500_groundtruth.txt");
  RISE_REQUIRE_DATASET(noisy, "posegraph/sphere2500.txt");
  const double sqrt_reading = Sphere2500Chi2PerDof(truth, noisy, InformationConvention::kAuto);
  const double info_reading = Sphere2500Chi2PerDof(truth, noisy, InformationConvention::kInformation);
  std::cout << "sphere2500 chi2/dof at ground truth: square-root reading " << sqrt_reading << ", information reading "
            << info_reading << "\n";
  EXPECT_GE(sqrt_reading, 0.9);
  EXPECT_LE(sqrt_reading, 1.15);
  EXPECT_LT(info_reading, 0.6);
}

}  // namespace
}  // namespace rise
