// SPDX-License-Identifier: BSD-3-Clause
// WritePoseGraphEdge3 and WritePoseGraphG2o (declared in rise/io/pose_graph.h).
#include <array>
#include <cstdio>
#include <functional>
#include <ostream>
#include <string>

#include <Eigen/Geometry>

#include "rise/core/se3.h"
#include "rise/core/so3.h"
#include "rise/io/pose_graph.h"

#include "pose_graph_information.h"

namespace rise {
namespace {

namespace fs = std::filesystem;

// 17 significant digits: every double prints to a string that parses back to
// the same double.
void AppendNumber(double v, std::string* line) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), " %.17g", v);
  *line += buf;
}

// x y z roll pitch yaw of the pose (w, t).
void AppendToroPose(const std::array<double, 6>& pose, std::string* line) {
  const Eigen::Vector3d w(pose[0], pose[1], pose[2]);
  const Eigen::Vector3d rpy = RotationMatrixToRollPitchYaw(AngleAxisToRotationMatrix(w));
  for (int k = 3; k < 6; ++k) AppendNumber(pose[k], line);
  for (int k = 0; k < 3; ++k) AppendNumber(rpy[k], line);
}

// x y z qx qy qz qw of the pose (w, t).
void AppendQuatPose(const std::array<double, 6>& pose, std::string* line) {
  const Eigen::Quaterniond q = AngleAxisToQuaternion(Eigen::Vector3d(pose[0], pose[1], pose[2])).normalized();
  for (int k = 3; k < 6; ++k) AppendNumber(pose[k], line);
  AppendNumber(q.x(), line);
  AppendNumber(q.y(), line);
  AppendNumber(q.z(), line);
  AppendNumber(q.w(), line);
}

Status CheckIds(const PoseGraph& graph) {
  for (int e = 0; e < graph.num_edges(); ++e) {
    const PoseGraph::Edge& edge = graph.edges[e];
    if (edge.i < 0 || edge.j < 0 || edge.i >= graph.num_poses() || edge.j >= graph.num_poses() || edge.i == edge.j) {
      return Status::InvalidArgument("pose graph edge " + std::to_string(e) + ": " + std::to_string(edge.i) + " -> " +
                                     std::to_string(edge.j) + " with " + std::to_string(graph.num_poses()) + " poses");
    }
  }
  return Status::Ok();
}

Status Publish(const fs::path& path, const std::function<Status(std::ostream&)>& write, FileTransaction* transaction) {
  if (transaction != nullptr) return transaction->Add(path, write);
  return WriteFileAtomically(path, write);
}

}  // namespace

Status WritePoseGraphEdge3(const PoseGraph& graph,
                           const fs::path& path,
                           bool write_vertices,
                           FileTransaction* transaction) {
  if (Status s = CheckIds(graph); !s.ok()) return s;
  return Publish(
      path,
      [&](std::ostream& os) {
        std::string line;
        if (write_vertices) {
          for (int k = 0; k < graph.num_poses(); ++k) {
            line = "VERTEX3 " + std::to_string(k);
            AppendToroPose(graph.poses[k], &line);
            os << line << '\n';
          }
        }
        for (const PoseGraph::Edge& edge : graph.edges) {
          line = "EDGE3 " + std::to_string(edge.i) + " " + std::to_string(edge.j);
          AppendToroPose(edge.measurement, &line);
          const std::array<double, 21> entries = internal::SqrtInformationToFileEntries(
              edge.sqrt_information, /*square_root=*/true, internal::EdgeMatrixLayout::kEdge3);
          for (double v : entries) AppendNumber(v, &line);
          os << line << '\n';
        }
        return os ? Status::Ok() : Status::IoError(path.string() + ": write failed");
      },
      transaction);
}

Status WritePoseGraphG2o(const PoseGraph& graph, const fs::path& path, FileTransaction* transaction) {
  if (Status s = CheckIds(graph); !s.ok()) return s;
  return Publish(
      path,
      [&](std::ostream& os) {
        std::string line;
        for (int k = 0; k < graph.num_poses(); ++k) {
          line = "VERTEX_SE3:QUAT " + std::to_string(k);
          AppendQuatPose(graph.poses[k], &line);
          os << line << '\n';
        }
        for (const PoseGraph::Edge& edge : graph.edges) {
          line = "EDGE_SE3:QUAT " + std::to_string(edge.i) + " " + std::to_string(edge.j);
          AppendQuatPose(edge.measurement, &line);
          const std::array<double, 21> entries = internal::SqrtInformationToFileEntries(
              edge.sqrt_information, /*square_root=*/false, internal::EdgeMatrixLayout::kSe3Quat);
          for (double v : entries) AppendNumber(v, &line);
          os << line << '\n';
        }
        return os ? Status::Ok() : Status::IoError(path.string() + ": write failed");
      },
      transaction);
}

}  // namespace rise
