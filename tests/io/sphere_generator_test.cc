// SPDX-License-Identifier: BSD-3-Clause
// GenerateSphereInstance (the paper's sphere2500 instances): sizes and edge
// order, determinism per seed, noise-free instances agree with the ground
// truth, the noise is what the information claims (chi2/dof ~ 1 at the ground
// truth), and the EDGE3 / g2o writers round-trip through ReadPoseGraph.
#include "rise/io/sphere_generator.h"

#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>
#include <unistd.h>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <gtest/gtest.h>

#include "rise/core/se3.h"
#include "rise/io/pose_graph.h"
#include "rise/model/problem.h"

namespace rise {
namespace {

namespace fs = std::filesystem;

Vector6d ToVector(const std::array<double, 6>& a) { return Eigen::Map<const Vector6d>(a.data()); }

// |Log(a^-1 b)|: how far apart two poses are (rotation and translation mixed,
// which is fine for "equal up to rounding" checks).
double PoseDistance(const std::array<double, 6>& a, const std::array<double, 6>& b) {
  return Se3Log(Se3Compose(Se3Inverse(ToVector(a)), ToVector(b))).norm();
}

// S = sum of squared whitened residuals of `graph`'s edges at `poses`.
double Chi2(const PoseGraph& graph, const std::vector<std::array<double, 6>>& poses) {
  PoseGraph at = graph;
  at.poses = poses;
  Problem problem;
  AddPoseGraphToProblem(at, RobustKernel(), &problem);
  return problem.Objective();
}

class SphereGeneratorTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ =
        fs::temp_directory_path() / ("rise_sphere_generator_test_" + std::to_string(::getpid()) + "_" + info->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  fs::path dir_;
};

TEST_F(SphereGeneratorTest, DefaultInstanceHasTheSphere2500Sizes) {
  SphereOptions options;
  options.seed = 1;
  const SphereInstance instance = GenerateSphereInstance(options);
  // 2500 poses; 2499 odometry edges and 2500 - 50 loop closures (the same
  // 4949 as the sphere2500.txt that ships with iSAM).
  EXPECT_EQ(instance.graph.num_poses(), 2500);
  EXPECT_EQ(static_cast<int>(instance.ground_truth.size()), 2500);
  EXPECT_EQ(instance.graph.num_edges(), 4949);
  EXPECT_TRUE(instance.graph.has_initial_poses);
  // iSAM's order: per pose, odometry first, then the loop closure one turn back.
  EXPECT_EQ(instance.graph.edges[0].i, 0);
  EXPECT_EQ(instance.graph.edges[0].j, 1);
  const int first_closure = 49;  // after the odometry edges of poses 1..49
  EXPECT_EQ(instance.graph.edges[first_closure].i, 49);
  EXPECT_EQ(instance.graph.edges[first_closure].j, 50);
  EXPECT_EQ(instance.graph.edges[first_closure + 1].i, 0);
  EXPECT_EQ(instance.graph.edges[first_closure + 1].j, 50);
  // Information diag(1 / sigma) in rise's (rotation, translation) order.
  Vector6d diag;
  diag << 25, 25, 25, 10, 10, 10;
  for (const PoseGraph::Edge& edge : instance.graph.edges) {
    ASSERT_LT((edge.sqrt_information - Matrix6d(diag.asDiagonal())).cwiseAbs().maxCoeff(), 1e-12);
  }
  // The geometry: every true position on the sphere of radius 50 centred at
  // (0, 0, -50), the first at the bottom, the last at the top.
  for (const auto& pose : instance.ground_truth) {
    ASSERT_NEAR(Eigen::Vector3d(pose[3], pose[4], pose[5] + 50.0).norm(), 50.0, 1e-9);
  }
  EXPECT_GT(instance.ground_truth.front()[5], -1.0);
  EXPECT_LT(instance.ground_truth.back()[5], -99.0);
  // The initial estimate starts at the truth and drifts.
  EXPECT_EQ(PoseDistance(instance.graph.poses[0], instance.ground_truth[0]), 0.0);
  EXPECT_GT(PoseDistance(instance.graph.poses[2499], instance.ground_truth[2499]), 1.0);
}

TEST_F(SphereGeneratorTest, SmallInstanceSizesWithAndWithoutLoopClosures) {
  SphereOptions options;
  options.steps = 10;
  options.slices = 4;
  EXPECT_EQ(GenerateSphereInstance(options).graph.num_edges(), 39 + 30);
  options.loop_closures = false;
  EXPECT_EQ(GenerateSphereInstance(options).graph.num_edges(), 39);
}

TEST_F(SphereGeneratorTest, DeterministicPerSeedAndSeedsDiffer) {
  SphereOptions options;
  options.steps = 10;
  options.slices = 10;
  options.seed = 7;
  const SphereInstance a = GenerateSphereInstance(options);
  const SphereInstance b = GenerateSphereInstance(options);
  options.seed = 8;
  const SphereInstance c = GenerateSphereInstance(options);
  ASSERT_EQ(a.graph.num_edges(), c.graph.num_edges());
  int differing = 0;
  for (int e = 0; e < a.graph.num_edges(); ++e) {
    EXPECT_EQ(a.graph.edges[e].measurement, b.graph.edges[e].measurement) << "edge " << e;
    differing += a.graph.edges[e].measurement != c.graph.edges[e].measurement;
  }
  EXPECT_EQ(a.graph.poses, b.graph.poses);
  EXPECT_EQ(differing, a.graph.num_edges());
  EXPECT_EQ(a.ground_truth, c.ground_truth);  // only the noise depends on the seed
}

TEST_F(SphereGeneratorTest, WithoutNoiseMeasurementsAndInitialEstimateAreTheTruth) {
  SphereOptions options;
  options.noise = false;
  const SphereInstance instance = GenerateSphereInstance(options);
  for (const PoseGraph::Edge& edge : instance.graph.edges) {
    const Vector6d relative =
        Se3Compose(Se3Inverse(ToVector(instance.ground_truth[edge.i])), ToVector(instance.ground_truth[edge.j]));
    ASSERT_LT(Se3Log(Se3Compose(Se3Inverse(relative), ToVector(edge.measurement))).norm(), 1e-12)
        << edge.i << " -> " << edge.j;
  }
  // Integrating 2499 exact steps accumulates only rounding.
  for (int k = 0; k < instance.graph.num_poses(); ++k) {
    ASSERT_LT(PoseDistance(instance.graph.poses[k], instance.ground_truth[k]), 1e-9) << "pose " << k;
  }
  // Hence a zero objective at the truth (and at the initial estimate).
  EXPECT_LT(Chi2(instance.graph, instance.ground_truth), 1e-18);
}

// Noise on (x, y, z, yaw, pitch, roll) with the sigmas the information
// states: the whitened residuals at the truth are ~N(0, 1) to first order, so
// chi2 / dof ~ 1 with a standard deviation sqrt(2 / 29694) = 0.8% per instance
// (the Euler-angle to rotation-vector map is within 0.2% of an isometry at
// these small relative rotations).
TEST_F(SphereGeneratorTest, WhitenedResidualsAtTheTruthHaveUnitVariance) {
  for (std::uint64_t seed : {1u, 2u}) {
    SphereOptions options;
    options.seed = seed;
    const SphereInstance instance = GenerateSphereInstance(options);
    const double chi2_per_dof = Chi2(instance.graph, instance.ground_truth) / (6.0 * instance.graph.num_edges());
    EXPECT_NEAR(chi2_per_dof, 1.0, 0.03) << "seed " << seed;
  }
}

TEST_F(SphereGeneratorTest, WrittenAsEdge3AndG2oReadsBackTheSameGraph) {
  SphereOptions options;
  options.steps = 10;
  options.slices = 6;
  options.seed = 3;
  const SphereInstance instance = GenerateSphereInstance(options);
  const PoseGraph& graph = instance.graph;
  const fs::path edge3 = dir_ / "sphere.txt";
  const fs::path g2o = dir_ / "sphere.g2o";
  ASSERT_TRUE(WritePoseGraphEdge3(graph, edge3).ok());
  ASSERT_TRUE(WritePoseGraphG2o(graph, g2o).ok());
  for (const fs::path& path : {edge3, g2o}) {
    const Result<PoseGraph> read = ReadPoseGraph(path);
    ASSERT_TRUE(read.ok()) << read.status().message();
    ASSERT_EQ(read->num_poses(), graph.num_poses()) << path;
    ASSERT_EQ(read->num_edges(), graph.num_edges()) << path;
    EXPECT_TRUE(read->has_initial_poses);
    for (int k = 0; k < graph.num_poses(); ++k) {
      EXPECT_LT(PoseDistance(read->poses[k], graph.poses[k]), 1e-12) << path << " pose " << k;
    }
    for (int e = 0; e < graph.num_edges(); ++e) {
      const PoseGraph::Edge& a = graph.edges[e];
      const PoseGraph::Edge& b = read->edges[e];
      EXPECT_EQ(a.i, b.i);
      EXPECT_EQ(a.j, b.j);
      EXPECT_LT(PoseDistance(a.measurement, b.measurement), 1e-12) << path << " edge " << e;
      EXPECT_LT((a.sqrt_information - b.sqrt_information).cwiseAbs().maxCoeff(), 1e-12) << path << " edge " << e;
    }
    EXPECT_NEAR(Chi2(*read, instance.ground_truth),
                Chi2(graph, instance.ground_truth),
                1e-9 * Chi2(graph, instance.ground_truth));
  }
  // Without vertices the reader chains odometry from the identity: the same
  // graph up to a rigid motion, so the same objective at the chained poses.
  const fs::path edges_only = dir_ / "edges_only.txt";
  ASSERT_TRUE(WritePoseGraphEdge3(graph, edges_only, /*write_vertices=*/false).ok());
  const Result<PoseGraph> chained = ReadPoseGraph(edges_only);
  ASSERT_TRUE(chained.ok()) << chained.status().message();
  EXPECT_FALSE(chained->has_initial_poses);
  EXPECT_NEAR(Chi2(*chained, chained->poses), Chi2(graph, graph.poses), 1e-9 * Chi2(graph, graph.poses));
}

// A non-diagonal information survives both writers (the permutation, the
// Cholesky factor and g2o's quaternion scaling are each inverted exactly).
TEST_F(SphereGeneratorTest, WritersKeepAFullInformationMatrix) {
  PoseGraph graph;
  graph.poses = {{0, 0, 0, 0, 0, 0}, {0.1, -0.2, 0.3, 1, 2, 3}};
  PoseGraph::Edge edge;
  edge.i = 0;
  edge.j = 1;
  edge.measurement = {0.1, -0.2, 0.3, 1, 2, 3};
  Matrix6d A = Matrix6d::Random();
  const Matrix6d lambda = A.transpose() * A + 6.0 * Matrix6d::Identity();
  edge.sqrt_information = Eigen::LLT<Matrix6d>(lambda).matrixU();
  graph.edges.push_back(edge);
  for (const char* name : {"full.txt", "full.g2o"}) {
    const fs::path path = dir_ / name;
    const Status s = std::string(name).find("g2o") != std::string::npos ? WritePoseGraphG2o(graph, path)
                                                                        : WritePoseGraphEdge3(graph, path);
    ASSERT_TRUE(s.ok()) << s.message();
    const Result<PoseGraph> read = ReadPoseGraph(path);
    ASSERT_TRUE(read.ok()) << read.status().message();
    const Matrix6d& S = read->edges[0].sqrt_information;
    EXPECT_LT((S.transpose() * S - lambda).cwiseAbs().maxCoeff(), 1e-12 * lambda.cwiseAbs().maxCoeff()) << name;
  }
}

TEST_F(SphereGeneratorTest, WriterRejectsBadIdsAndLeavesNoFile) {
  PoseGraph graph;
  graph.poses.resize(2);
  PoseGraph::Edge edge;
  edge.i = 0;
  edge.j = 2;
  graph.edges.push_back(edge);
  const fs::path path = dir_ / "bad.txt";
  const Status s = WritePoseGraphEdge3(graph, path);
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.message().find("0 -> 2"), std::string::npos) << s.message();
  EXPECT_FALSE(fs::exists(path));
}

TEST_F(SphereGeneratorTest, ValidateNamesTheField) {
  SphereOptions options;
  options.steps = 0;
  EXPECT_NE(options.Validate().message().find("SphereOptions::steps = 0"), std::string::npos);
  options = SphereOptions();
  options.sigmas[4] = 0.0;
  EXPECT_NE(options.Validate().message().find("sigmas[4] (pitch)"), std::string::npos);
  // 1 / sigma^2 underflows to 0 beyond about 1e154: a singular information
  // that the generator's factorization would abort on.
  options = SphereOptions();
  options.sigmas[0] = 1e170;
  EXPECT_NE(options.Validate().message().find("must be in [1e-150, 1e150]"), std::string::npos)
      << options.Validate().message();
  options = SphereOptions();
  options.start_radius = 60.0;
  EXPECT_FALSE(options.Validate().ok());
  EXPECT_TRUE(SphereOptions().Validate().ok());
}

}  // namespace
}  // namespace rise
