// SPDX-License-Identifier: BSD-3-Clause
// The pose-graph feed: one pose per update, with the edges that end at it,
// in SE(3) or in Euler angles (g2o's and the paper's parametrizations).
#include <string>

#include <Eigen/Dense>

#include "feed_run.h"
#include "rise/core/se3.h"
#include "rise/model/euler_pose_factors.h"
#include "rise/model/se3_factors.h"
#include "rise/online/feeds.h"

namespace rise {
namespace {

using internal::Finish;
using internal::InvalidOptions;
using internal::RecordStep;

// P^T S P with P mapping (x, y, z, yaw, pitch, roll) to rise's (phi_x, phi_y,
// phi_z, t): an error e in Euler order is P e in rise order, so S P e is the
// same whitened residual to first order; P^T on the left keeps an upper
// triangular S's block structure in the new order.
Matrix6d EulerOrderSqrtInformation(const Matrix6d& s) {
  // rise component k is Euler component kFromEuler[k].
  constexpr int kFromEuler[6] = {5, 4, 3, 0, 1, 2};
  Matrix6d out;
  for (int a = 0; a < 6; ++a) {
    for (int b = 0; b < 6; ++b) out(kFromEuler[a], kFromEuler[b]) = s(a, b);
  }
  return out;
}

}  // namespace

OnlineRun SolvePoseGraphOnline(const PoseGraph& graph, const OnlineRunOptions& options,
                               std::vector<std::array<double, 6>>* poses_out) {
  OnlineRun run;
  if (InvalidOptions(options, &run)) return run;
  IncrementalSolver solver(options.incremental);
  const int n = graph.num_poses();
  std::vector<std::vector<int>> edges_ending_at(n);
  for (int e = 0; e < graph.num_edges(); ++e) {
    const PoseGraph::Edge& edge = graph.edges[e];
    RISE_CHECK(edge.i >= 0 && edge.i < n && edge.j >= 0 && edge.j < n && edge.i != edge.j);
    edges_ending_at[std::max(edge.i, edge.j)].push_back(e);
  }
  const bool euler = options.pose_parametrization == PoseParametrization::kEuler;
  // One gauge per part of the graph: each part's first pose is held constant.
  std::vector<bool> anchor(n, false);
  for (const std::vector<int>& part : PoseGraphComponents(graph)) anchor[part.front()] = true;
  std::vector<int> ids(n, -1);
  for (int k = 0; k < n; ++k) {
    Vector6d init = Eigen::Map<const Vector6d>(graph.poses[k].data());
    if (k > 0) {
      Vector6d previous = Eigen::Map<const Vector6d>(solver.problem().values(ids[k - 1]));
      if (euler) previous = Se3FromEulerPose(previous);
      for (int e : edges_ending_at[k]) {
        const PoseGraph::Edge& edge = graph.edges[e];
        const Vector6d z = Eigen::Map<const Vector6d>(edge.measurement.data());
        if (edge.i == k - 1 && edge.j == k) {
          init = Se3Compose(previous, z);
          break;
        }
        if (edge.i == k && edge.j == k - 1) {
          init = Se3Compose(previous, Se3Inverse(z));
          break;
        }
      }
    }
    if (euler) {
      init = EulerPoseFromSe3(init);
      ids[k] = solver.AddVariable(Manifold::kEuclidean, VariableRole::kPose, init.data(), 6);
    } else {
      ids[k] = solver.AddVariable(Manifold::kSe3, VariableRole::kPose, init.data(), 6);
    }
    if (anchor[k]) solver.SetConstant(ids[k], true);
    for (int e : edges_ending_at[k]) {
      const PoseGraph::Edge& edge = graph.edges[e];
      const Vector6d z = Eigen::Map<const Vector6d>(edge.measurement.data());
      if (euler) {
        solver.AddFactor(std::make_unique<EulerPose3BetweenFactor>(ids[edge.i], ids[edge.j], EulerPoseFromSe3(z),
                                                                   EulerOrderSqrtInformation(edge.sqrt_information)),
                         options.kernel);
      } else {
        solver.AddFactor(std::make_unique<Se3BetweenFactor>(ids[edge.i], ids[edge.j], z, edge.sqrt_information),
                         options.kernel);
      }
    }
    if (RecordStep(&solver, k, options, &run, false).update.failed) break;
  }
  Finish(&solver, options, &run);
  run.factors = solver.problem().num_factors();
  if (poses_out != nullptr) {
    *poses_out = graph.poses;
    for (int k = 0; k < n; ++k) {
      if (ids[k] < 0) continue;
      Vector6d pose = Eigen::Map<const Vector6d>(solver.problem().values(ids[k]));
      if (euler) pose = Se3FromEulerPose(pose);
      std::copy(pose.data(), pose.data() + 6, (*poses_out)[k].begin());
    }
  }
  return run;
}

Result<PoseParametrization> ParsePoseParametrization(const std::string& name) {
  if (name == "se3") return PoseParametrization::kSe3;
  if (name == "euler") return PoseParametrization::kEuler;
  return Status::InvalidArgument("unknown parametrization '" + name + "': expected se3 or euler");
}

const char* PoseParametrizationName(PoseParametrization p) {
  return p == PoseParametrization::kSe3 ? "se3" : "euler";
}

}  // namespace rise
