// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_IO_POSE_GRAPH_H_
#define RISE_IO_POSE_GRAPH_H_

#include <array>
#include <filesystem>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "rise/core/status.h"
#include "rise/io/atomic_file.h"
#include "rise/model/problem.h"
#include "rise/model/robust_kernel.h"

namespace rise {

// A 3-D pose graph as read from a file, in rise's conventions: poses and
// measurements are (w, t) (angle-axis, translation; rise/core/se3.h), and every
// 6x6 matrix is in the SE(3) tangent order (rotation, translation).
struct PoseGraph {
  std::vector<std::array<double, 6>> poses;  // T_k = (R(w), t), x_world = R x_body + t.
  bool has_initial_poses = false;            // false: poses chained from odometry (see ReadPoseGraph).
  struct Edge {
    int i = 0;
    int j = 0;
    std::array<double, 6> measurement{};  // (w, t) of T_i^-1 T_j.
    // Upper triangular S (positive diagonal), S^T S = information of
    // Log(T_ij^-1 T_i^-1 T_j), rotation first: the Se3BetweenFactor's S.
    Eigen::Matrix<double, 6, 6> sqrt_information = Eigen::Matrix<double, 6, 6>::Identity();
  };
  std::vector<Edge> edges;

  int num_poses() const { return static_cast<int>(poses.size()); }
  int num_edges() const { return static_cast<int>(edges.size()); }
};

// How the 21 matrix entries of an edge line are read.
enum class InformationConvention {
  kAuto,         // kSquareRoot for EDGE3 (iSAM's reading of sphere2500.txt), kInformation for EDGE_SE3:QUAT (g2o).
  kSquareRoot,   // Upper-triangular square-root information S (S^T S = information).
  kInformation,  // Upper triangle of the (symmetric) information matrix.
};

// Reads a 3-D pose graph; the format is detected per line from its tag
// (blank lines and lines starting with '#' are skipped):
//   VERTEX3 id x y z roll pitch yaw                      (TORO / iSAM)
//   EDGE3 i j x y z roll pitch yaw [21 numbers]          (TORO / iSAM)
//   VERTEX_SE3:QUAT id x y z qx qy qz qw                 (g2o)
//   EDGE_SE3:QUAT i j x y z qx qy qz qw 21 numbers       (g2o)
// Rotations: R = Rz(yaw) Ry(pitch) Rx(roll) for TORO; quaternions are
// normalized (their norm must be within 1e-3 of 1). The 21 numbers are the
// row-major upper triangle of a 6x6 matrix, in the file's order: (x, y, z,
// roll, pitch, yaw) for EDGE3, (x, y, z, qx, qy, qz) for EDGE_SE3:QUAT. An
// EDGE3 without them (TORO's sphere_smallnoise.graph) gets unit information.
// Conversion to rise's error Log(T_ij^-1 T_i^-1 T_j) = (phi, rho):
//   - EDGE3: (roll, pitch, yaw) errors are read as (phi_x, phi_y, phi_z) and
//     (x, y, z) as rho, which agree to first order at zero error.
//   - EDGE_SE3:QUAT: g2o's error is (t, qvec) of the same E, with qvec the
//     quaternion's vector part, qvec = phi / 2 + O(|phi|^3) and t = rho +
//     O(|phi| |rho|). So e_g2o = D e_rise with D = diag(I, I/2) in g2o's order,
//     and Lambda_rise = D^T Lambda_g2o D: the rotation block is divided by 4,
//     the rotation-translation blocks by 2.
// The information is then permuted to (rotation, translation) order and
// factored by Cholesky into the upper-triangular S of PoseGraph::Edge.
// Vertex ids must be 0, 1, 2, ... in file order (vertex and edge lines may
// interleave). Without any vertex line, poses are 0..max id and initialised
// by chaining odometry from the identity at pose 0: T_{k+1} = T_k T_{k,k+1},
// using the first edge between k and k+1 (either direction).
// Whole or nothing: an unknown tag, a wrong field count, a non-numeric or
// non-finite value, a bad id (negative, out of order, duplicate, i == j, or a
// pose that never appears), a non-unit quaternion, an information matrix that
// is not positive definite, a pose that odometry cannot reach, or an empty
// file give a ParseError "path:line: expected ..., found ...".
Result<PoseGraph> ReadPoseGraph(const std::filesystem::path& path,
                                InformationConvention convention = InformationConvention::kAuto);

// Writes `graph` as TORO / iSAM text that ReadPoseGraph reads back: when
// write_vertices, "VERTEX3 id x y z roll pitch yaw" for every pose, then per
// edge "EDGE3 i j x y z roll pitch yaw" and the 21 entries of an
// upper-triangular square-root information in (x, y, z, roll, pitch, yaw)
// order (iSAM's EDGE3 reading, so InformationConvention::kAuto reads it back).
// Numbers are printed with 17 significant digits: reading back reproduces
// poses, measurements and S up to the rounding of the roll-pitch-yaw and
// Cholesky conversions (~1e-15 relative). Without vertices a reader chains
// poses from odometry at the identity instead of using graph.poses.
// Atomic: a temporary beside `path`, renamed into place (or staged in
// `transaction` when given, published by its Commit).
Status WritePoseGraphEdge3(const PoseGraph& graph,
                           const std::filesystem::path& path,
                           bool write_vertices = true,
                           FileTransaction* transaction = nullptr);

// Writes `graph` as g2o text: "VERTEX_SE3:QUAT id x y z qx qy qz qw" per pose,
// then "EDGE_SE3:QUAT i j x y z qx qy qz qw" with the 21 entries of the upper
// triangle of g2o's information (x, y, z, qx, qy, qz order; the inverse of the
// reader's conversion), 17 significant digits. Atomic like WritePoseGraphEdge3.
Status WritePoseGraphG2o(const PoseGraph& graph,
                         const std::filesystem::path& path,
                         FileTransaction* transaction = nullptr);

// Variable and factor ids of a pose graph inside a Problem.
struct PoseGraphIds {
  std::vector<int> poses;    // Manifold::kSe3, VariableRole::kPose, in pose order.
  std::vector<int> factors;  // One Se3BetweenFactor per edge, in edge order.
};

// Adds every pose and one Se3BetweenFactor per edge (with `kernel`) to
// `problem`. The gauge (6 DoF) is left free: hold ids.poses[0] constant or add
// an Se3PriorFactor before solving.
PoseGraphIds AddPoseGraphToProblem(const PoseGraph& graph, const RobustKernel& kernel, Problem* problem);

// The poses that edges connect, as connected components ordered by their
// smallest pose (so pose 0's comes first), each sorted. One component per
// pose in a graph without edges. A graph in several parts has a gauge per
// part: the solvers hold each part's first pose constant.
std::vector<std::vector<int>> PoseGraphComponents(const PoseGraph& graph);
// "3 parts: poses 0-99 (100 poses), 100-149 (50), 150 (1)" for a warning;
// a part that is not one run of ids is shown by its first pose and size.
std::string DescribeComponents(const std::vector<std::vector<int>>& components);

}  // namespace rise

#endif  // RISE_IO_POSE_GRAPH_H_
