// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_SRC_IO_POSE_GRAPH_INFORMATION_H_
#define RISE_SRC_IO_POSE_GRAPH_INFORMATION_H_

#include <array>

#include "rise/core/se3.h"

namespace rise::internal {

// The two edge formats whose 21 matrix entries rise reads and writes.
enum class EdgeMatrixLayout {
  kEdge3,    // TORO / iSAM EDGE3: file order (x, y, z, roll, pitch, yaw).
  kSe3Quat,  // g2o EDGE_SE3:QUAT: file order (x, y, z, qx, qy, qz), rotation error qvec ~ phi / 2.
};

// The one conversion between an edge line's 21 numbers and PoseGraph::Edge's
// sqrt_information S (upper triangular, S^T S = information of rise's error
// Log(T_ij^-1 T_i^-1 T_j), rotation first). See ReadPoseGraph's comment in
// rise/io/pose_graph.h for the reasoning behind each step.
//
// `upper` is the 6x6 matrix whose upper triangle holds the file's entries in
// file order (the strict lower triangle is ignored). square_root: the entries
// are an upper-triangular square root M (information M^T M), else the upper
// triangle of the information itself. Returns false, leaving *S unspecified,
// when the information is not (numerically) positive definite.
bool FileMatrixToSqrtInformation(const Matrix6d& upper, bool square_root, EdgeMatrixLayout layout, Matrix6d* S);

// The inverse: the 21 entries (row-major upper triangle, file order) that
// FileMatrixToSqrtInformation maps back to S (up to rounding). square_root:
// an upper-triangular Cholesky factor of the file-order information (what
// iSAM writes for EDGE3), else the information's upper triangle (g2o).
std::array<double, 21> SqrtInformationToFileEntries(const Matrix6d& S, bool square_root, EdgeMatrixLayout layout);

}  // namespace rise::internal

#endif  // RISE_SRC_IO_POSE_GRAPH_INFORMATION_H_
