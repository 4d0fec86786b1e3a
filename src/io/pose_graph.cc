// SPDX-License-Identifier: BSD-3-Clause
#include "rise/io/pose_graph.h"

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <string>
#include <string_view>
#include <utility>

#include <Eigen/Geometry>
#include <climits>

#include "rise/core/se3.h"
#include "rise/core/so3.h"
#include "rise/model/se3_factors.h"

#include "file_bytes.h"
#include "text_tokens.h"
#include "pose_graph_information.h"

namespace rise {
namespace {

namespace fs = std::filesystem;

using internal::IsSpace;
using internal::ParseFiniteDouble;
using internal::ParseInt64;
using internal::Quote;
using internal::ReadWholeFile;

Vector6d ToVector(const std::array<double, 6>& a) { return Eigen::Map<const Vector6d>(a.data()); }

std::array<double, 6> ToArray(const Vector6d& v) {
  std::array<double, 6> a;
  for (int k = 0; k < 6; ++k) a[k] = v[k];
  return a;
}

enum class Tag { kVertex3, kEdge3, kVertexQuat, kEdgeQuat };

struct EdgeSource {
  int line;
  Tag tag;
};

class PoseGraphParser {
 public:
  PoseGraphParser(const fs::path& path, InformationConvention convention)
      : path_(path.string()), convention_(convention) {}

  Result<PoseGraph> Parse(std::string_view text) {
    size_t pos = 0;
    int line = 0;
    while (pos < text.size()) {
      size_t end = text.find('\n', pos);
      if (end == std::string_view::npos) end = text.size();
      ++line;
      fields_.clear();
      SplitFields(text.substr(pos, end - pos));
      pos = end + 1;
      if (fields_.empty() || fields_[0][0] == '#') continue;
      const Status status = ParseLine(line);
      if (!status.ok()) return status;
    }
    if (graph_.edges.empty() && num_vertices_ == 0) {
      return Status::ParseError(path_ + ":" + std::to_string(line == 0 ? 1 : line) +
                                ": expected VERTEX3, EDGE3, VERTEX_SE3:QUAT or EDGE_SE3:QUAT lines, found " +
                                (line == 0 ? "an empty file" : "none"));
    }
    const Status status = num_vertices_ > 0 ? CheckEdgesAgainstVertices() : ChainOdometry();
    if (!status.ok()) return status;
    return std::move(graph_);
  }

 private:
  void SplitFields(std::string_view s) {
    size_t i = 0;
    while (i < s.size()) {
      while (i < s.size() && IsSpace(s[i])) ++i;
      if (i == s.size()) break;
      const size_t begin = i;
      while (i < s.size() && !IsSpace(s[i])) ++i;
      fields_.push_back(s.substr(begin, i - begin));
    }
  }

  Status Error(int line, const std::string& what) const {
    return Status::ParseError(path_ + ":" + std::to_string(line) + ": " + what);
  }

  Status ParseLine(int line) {
    const std::string_view tag = fields_[0];
    const int n = static_cast<int>(fields_.size()) - 1;  // Numbers after the tag.
    if (tag == "VERTEX3") {
      if (n != 7) return FieldCount(line, "7 numbers after VERTEX3 (id x y z roll pitch yaw)", n);
      return ParseVertex(line, Tag::kVertex3);
    }
    if (tag == "VERTEX_SE3:QUAT") {
      if (n != 8) return FieldCount(line, "8 numbers after VERTEX_SE3:QUAT (id x y z qx qy qz qw)", n);
      return ParseVertex(line, Tag::kVertexQuat);
    }
    if (tag == "EDGE3") {
      if (n != 8 && n != 29) {
        return FieldCount(
            line, "8 or 29 numbers after EDGE3 (i j x y z roll pitch yaw, then optionally 21 matrix entries)", n);
      }
      return ParseEdge(line, Tag::kEdge3);
    }
    if (tag == "EDGE_SE3:QUAT") {
      if (n != 30)
        return FieldCount(
            line, "30 numbers after EDGE_SE3:QUAT (i j x y z qx qy qz qw, then 21 information entries)", n);
      return ParseEdge(line, Tag::kEdgeQuat);
    }
    return Error(line, "expected a VERTEX3, EDGE3, VERTEX_SE3:QUAT or EDGE_SE3:QUAT line, found tag " + Quote(tag));
  }

  Status FieldCount(int line, const std::string& expected, int found) const {
    return Error(line, std::string(fields_[0]) + ": expected " + expected + ", found " + std::to_string(found));
  }

  Status Id(int line, int field, const char* what, int* id) const {
    std::int64_t value = 0;
    if (!ParseInt64(fields_[field], &value) || value < 0 || value > INT_MAX - 1) {
      return Error(line,
                   std::string(fields_[0]) + " field " + std::to_string(field) + " (" + what +
                       "): expected a non-negative integer id, found " + Quote(fields_[field]));
    }
    *id = static_cast<int>(value);
    return Status::Ok();
  }

  Status Number(int line, int field, const char* what, double* value) const {
    if (!ParseFiniteDouble(fields_[field], value)) {
      return Error(line,
                   std::string(fields_[0]) + " field " + std::to_string(field) + " (" + what +
                       "): expected a finite number, found " + Quote(fields_[field]));
    }
    return Status::Ok();
  }

  // The pose (w, t) in fields [first, first + 6) (TORO) or [first, first + 7) (g2o).
  Status ParsePose(int line, int first, Tag tag, Vector6d* pose) const {
    static const char* const kToroNames[] = {"x", "y", "z", "roll", "pitch", "yaw"};
    static const char* const kQuatNames[] = {"x", "y", "z", "qx", "qy", "qz", "qw"};
    const bool toro = tag == Tag::kVertex3 || tag == Tag::kEdge3;
    double v[7];
    for (int k = 0; k < (toro ? 6 : 7); ++k) {
      const Status s = Number(line, first + k, toro ? kToroNames[k] : kQuatNames[k], &v[k]);
      if (!s.ok()) return s;
    }
    Eigen::Vector3d w;
    if (toro) {
      w = RotationMatrixToAngleAxis(RollPitchYawToRotationMatrix(v[3], v[4], v[5]));
    } else {
      const Eigen::Quaterniond q(v[6], v[3], v[4], v[5]);
      const double norm = q.norm();
      // Files print 6 significant digits or more: 1e-3 tolerates any rounding
      // while still catching a missing or swapped component.
      if (!(std::abs(norm - 1.0) <= 1e-3)) {
        return Error(
            line,
            std::string(fields_[0]) + ": expected a unit quaternion (qx qy qz qw), found norm " + std::to_string(norm));
      }
      w = QuaternionToAngleAxis(q);
    }
    *pose << w, v[0], v[1], v[2];
    return Status::Ok();
  }

  Status ParseVertex(int line, Tag tag) {
    int id = 0;
    Status s = Id(line, 1, "id", &id);
    if (!s.ok()) return s;
    if (id != num_vertices_) {
      return Error(line,
                   std::string(fields_[0]) + ": expected vertex id " + std::to_string(num_vertices_) +
                       " (ids must be 0, 1, 2, ... in file order), found " + std::to_string(id) +
                       (id < num_vertices_ ? " (a duplicate)" : ""));
    }
    Vector6d pose;
    s = ParsePose(line, 2, tag, &pose);
    if (!s.ok()) return s;
    graph_.poses.push_back(ToArray(pose));
    ++num_vertices_;
    return Status::Ok();
  }

  Status ParseEdge(int line, Tag tag) {
    PoseGraph::Edge edge;
    Status s = Id(line, 1, "i", &edge.i);
    if (!s.ok()) return s;
    s = Id(line, 2, "j", &edge.j);
    if (!s.ok()) return s;
    if (edge.i == edge.j) {
      return Error(line,
                   std::string(fields_[0]) + ": expected two different poses, found " + std::to_string(edge.i) +
                       " -> " + std::to_string(edge.j));
    }
    Vector6d measurement;
    s = ParsePose(line, 3, tag, &measurement);
    if (!s.ok()) return s;
    edge.measurement = ToArray(measurement);
    const int first_entry = tag == Tag::kEdge3 ? 9 : 10;
    if (static_cast<int>(fields_.size()) > first_entry) {
      s = ParseInformation(line, first_entry, tag, &edge.sqrt_information);
      if (!s.ok()) return s;
    }
    graph_.edges.push_back(edge);
    sources_.push_back({line, tag});
    return Status::Ok();
  }

  // 21 entries -> upper-triangular S in (rotation, translation) order.
  Status ParseInformation(int line, int first, Tag tag, Matrix6d* S) const {
    Matrix6d M = Matrix6d::Zero();  // Upper triangle, file order.
    int field = first;
    for (int r = 0; r < 6; ++r) {
      for (int c = r; c < 6; ++c, ++field) {
        const Status s = Number(line, field, "matrix entry", &M(r, c));
        if (!s.ok()) return s;
      }
    }
    bool square_root = tag == Tag::kEdge3;
    if (convention_ == InformationConvention::kSquareRoot) square_root = true;
    if (convention_ == InformationConvention::kInformation) square_root = false;
    const bool ok = internal::FileMatrixToSqrtInformation(
        M, square_root, tag == Tag::kEdge3 ? internal::EdgeMatrixLayout::kEdge3 : internal::EdgeMatrixLayout::kSe3Quat, S);
    if (!ok) {
      return Error(line,
                   std::string(fields_[0]) + ": expected a positive-definite " +
                       (square_root ? "information matrix (from the square root given)" : "information matrix") +
                       ", found a singular or indefinite one");
    }
    return Status::Ok();
  }

  Status CheckEdgesAgainstVertices() {
    for (size_t e = 0; e < graph_.edges.size(); ++e) {
      const PoseGraph::Edge& edge = graph_.edges[e];
      const int missing = std::max(edge.i, edge.j);
      if (missing >= num_vertices_) {
        return Error(sources_[e].line,
                     "edge " + std::to_string(edge.i) + " -> " + std::to_string(edge.j) +
                         ": expected poses among the " + std::to_string(num_vertices_) + " vertices, found pose " +
                         std::to_string(missing) + ", which never appears");
      }
    }
    graph_.has_initial_poses = true;
    return Status::Ok();
  }

  // No vertices: poses 0..max id, T_0 = I, T_{k+1} = T_k T_{k,k+1}.
  Status ChainOdometry() {
    int max_id = 0;
    for (const PoseGraph::Edge& edge : graph_.edges) max_id = std::max({max_id, edge.i, edge.j});
    // Ids are claims: m edges chain at most m + 1 poses, so a gap shows up
    // among the first m + 1 links and nothing is sized from max_id unchecked.
    const int num_links = static_cast<int>(std::min<std::int64_t>(max_id, std::int64_t{graph_.num_edges()} + 1));
    std::vector<int> odometry(num_links, -1);  // odometry[k]: first edge between k and k + 1.
    for (size_t e = 0; e < graph_.edges.size(); ++e) {
      const PoseGraph::Edge& edge = graph_.edges[e];
      const int k = std::min(edge.i, edge.j);
      if (std::abs(edge.i - edge.j) == 1 && k < num_links && odometry[k] < 0) odometry[k] = static_cast<int>(e);
    }
    for (int k = 0; k < num_links; ++k) {
      if (odometry[k] >= 0) continue;
      // Name the first edge that needs a pose the chain cannot reach.
      size_t e = 0;
      while (std::max(graph_.edges[e].i, graph_.edges[e].j) <= k) ++e;
      const PoseGraph::Edge& edge = graph_.edges[e];
      return Error(sources_[e].line,
                   "edge " + std::to_string(edge.i) + " -> " + std::to_string(edge.j) +
                       ": without vertex lines poses are chained from odometry; expected an edge between poses " +
                       std::to_string(k) + " and " + std::to_string(k + 1) + ", found none (pose " +
                       std::to_string(k + 1) + " never appears in the chain)");
    }
    graph_.poses.assign(max_id + 1, std::array<double, 6>{});
    Vector6d pose = Vector6d::Zero();
    for (int k = 0; k < max_id; ++k) {
      const PoseGraph::Edge& edge = graph_.edges[odometry[k]];
      const Vector6d step = ToVector(edge.measurement);
      pose = Se3Compose(pose, edge.i == k ? step : Se3Inverse(step));
      graph_.poses[k + 1] = ToArray(pose);
    }
    graph_.has_initial_poses = false;
    return Status::Ok();
  }

  std::string path_;
  InformationConvention convention_;
  std::vector<std::string_view> fields_;
  PoseGraph graph_;
  std::vector<EdgeSource> sources_;
  int num_vertices_ = 0;
};

}  // namespace

Result<PoseGraph> ReadPoseGraph(const fs::path& path, InformationConvention convention) {
  Result<std::string> text = ReadWholeFile(path);
  if (!text.ok()) return text.status();
  return PoseGraphParser(path, convention).Parse(*text);
}

std::vector<std::vector<int>> PoseGraphComponents(const PoseGraph& graph) {
  const int n = graph.num_poses();
  std::vector<int> parent(n);
  for (int k = 0; k < n; ++k) parent[k] = k;
  const auto find = [&](int k) {
    while (parent[k] != k) k = parent[k] = parent[parent[k]];
    return k;
  };
  for (const PoseGraph::Edge& e : graph.edges) {
    const int a = find(e.i), b = find(e.j);
    if (a != b) parent[std::max(a, b)] = std::min(a, b);  // the root is the part's smallest pose
  }
  std::vector<std::vector<int>> components;
  std::vector<int> index(n, -1);
  for (int k = 0; k < n; ++k) {
    const int root = find(k);
    if (index[root] < 0) {
      index[root] = static_cast<int>(components.size());
      components.emplace_back();
    }
    components[index[root]].push_back(k);
  }
  return components;
}

std::string DescribeComponents(const std::vector<std::vector<int>>& components) {
  std::string s = std::to_string(components.size()) + " parts: ";
  for (size_t c = 0; c < components.size(); ++c) {
    const std::vector<int>& part = components[c];
    if (c > 0) s += ", ";
    if (c == 4 && components.size() > 5) {
      s += "... (" + std::to_string(components.size() - 4) + " more)";
      break;
    }
    const bool run = part.back() - part.front() + 1 == static_cast<int>(part.size());
    if (part.size() == 1) {
      s += "pose " + std::to_string(part.front());
    } else if (run) {
      s += "poses " + std::to_string(part.front()) + "-" + std::to_string(part.back());
    } else {
      s += "pose " + std::to_string(part.front()) + " and " + std::to_string(part.size() - 1) + " others";
    }
    s += " (" + std::to_string(part.size()) + (c == 0 ? " poses)" : ")");
  }
  return s;
}

PoseGraphIds AddPoseGraphToProblem(const PoseGraph& graph, const RobustKernel& kernel, Problem* problem) {
  RISE_CHECK(problem != nullptr);
  PoseGraphIds ids;
  ids.poses.reserve(graph.poses.size());
  for (const std::array<double, 6>& pose : graph.poses) {
    ids.poses.push_back(problem->AddVariable(Manifold::kSe3, VariableRole::kPose, pose.data(), 6));
  }
  ids.factors.reserve(graph.edges.size());
  for (const PoseGraph::Edge& edge : graph.edges) {
    RISE_CHECK(edge.i >= 0 && edge.i < graph.num_poses() && edge.j >= 0 && edge.j < graph.num_poses())
        << "edge " << edge.i << " -> " << edge.j << " with " << graph.num_poses() << " poses";
    ids.factors.push_back(
        problem->AddFactor(std::make_unique<Se3BetweenFactor>(
                               ids.poses[edge.i], ids.poses[edge.j], ToVector(edge.measurement), edge.sqrt_information),
                           kernel));
  }
  return ids;
}

}  // namespace rise
