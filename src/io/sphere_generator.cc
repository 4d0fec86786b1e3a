// SPDX-License-Identifier: BSD-3-Clause
#include "rise/io/sphere_generator.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <string>

#include "rise/core/se3.h"
#include "rise/core/so3.h"

#include "pose_graph_information.h"

namespace rise {
namespace {

constexpr double kPi = 3.14159265358979323846;

// A cap that keeps steps * slices far from int overflow and the run bounded.
constexpr long long kMaxPoses = 10'000'000;

Vector6d ToVector(const std::array<double, 6>& a) { return Eigen::Map<const Vector6d>(a.data()); }

std::array<double, 6> ToArray(const Vector6d& v) {
  std::array<double, 6> a;
  for (int k = 0; k < 6; ++k) a[k] = v[k];
  return a;
}

// (w, t) of (x, y, z, R = Rz(yaw) Ry(pitch) Rx(roll)).
Vector6d PoseFromXyzYpr(double x, double y, double z, double yaw, double pitch, double roll) {
  Vector6d pose;
  pose << RotationMatrixToAngleAxis(RollPitchYawToRotationMatrix(roll, pitch, yaw)), x, y, z;
  return pose;
}

class Generator {
 public:
  explicit Generator(const SphereOptions& options) : options_(options), random_(options.seed) {
    // diag(1 / sigma) in EDGE3 file order (x, y, z, roll, pitch, yaw), read
    // exactly as an iSAM EDGE3 line with these 21 numbers is read.
    Matrix6d file_sqrt_information = Matrix6d::Zero();
    for (int k = 0; k < 3; ++k) file_sqrt_information(k, k) = 1.0 / options.sigmas[k];
    file_sqrt_information(3, 3) = 1.0 / options.sigmas[5];  // roll
    file_sqrt_information(4, 4) = 1.0 / options.sigmas[4];  // pitch
    file_sqrt_information(5, 5) = 1.0 / options.sigmas[3];  // yaw
    const bool ok = internal::FileMatrixToSqrtInformation(
        file_sqrt_information, /*square_root=*/true, internal::EdgeMatrixLayout::kEdge3, &sqrt_information_);
    RISE_CHECK(ok) << "sigmas must be finite and > 0 (SphereOptions::Validate)";
  }

  // T_a^-1 T_b as (x, y, z, yaw, pitch, roll), each perturbed by its sigma.
  PoseGraph::Edge Measure(int a, int b, const std::vector<std::array<double, 6>>& truth) {
    const Vector6d relative = Se3Compose(Se3Inverse(ToVector(truth[a])), ToVector(truth[b]));
    const Eigen::Vector3d rpy = RotationMatrixToRollPitchYaw(AngleAxisToRotationMatrix(relative.head<3>()));
    double v[6] = {relative[3], relative[4], relative[5], rpy[2], rpy[1], rpy[0]};
    if (options_.noise) {
      // Drawn in this order, one edge after another, as the original does.
      for (int k = 0; k < 6; ++k) v[k] += options_.sigmas[k] * normal_(random_);
    }
    PoseGraph::Edge edge;
    edge.i = a;
    edge.j = b;
    edge.measurement = ToArray(PoseFromXyzYpr(v[0], v[1], v[2], v[3], v[4], v[5]));
    edge.sqrt_information = sqrt_information_;
    return edge;
  }

 private:
  const SphereOptions& options_;
  std::mt19937_64 random_;
  std::normal_distribution<double> normal_{0.0, 1.0};
  Matrix6d sqrt_information_;
};

}  // namespace

Status SphereOptions::Validate() const {
  auto bad = [](const std::string& field, double value, const char* rule) {
    char buf[64];
    std::snprintf(buf, sizeof(buf), "%g", value);
    return Status::InvalidArgument("SphereOptions::" + field + " = " + buf + ": " + rule);
  };
  if (steps < 1) return bad("steps", steps, "must be >= 1");
  if (slices < 1) return bad("slices", slices, "must be >= 1");
  if (static_cast<long long>(steps) * slices > kMaxPoses) {
    return Status::InvalidArgument(
        "SphereOptions: steps * slices = " + std::to_string(static_cast<long long>(steps) * slices) +
        ": must be <= " + std::to_string(kMaxPoses));
  }
  if (!(radius > 0.0) || !std::isfinite(radius)) return bad("radius", radius, "must be finite and > 0");
  if (!(start_radius > 0.0) || !(start_radius < radius)) {
    return bad("start_radius", start_radius, "must be > 0 and < radius");
  }
  static const char* const kNames[6] = {"x", "y", "z", "yaw", "pitch", "roll"};
  for (int k = 0; k < 6; ++k) {
    // The information is diag(1 / sigma), so a zero sigma is invalid even
    // without noise; [1e-150, 1e150] keeps 1 / sigma^2 finite and normal
    // (beyond 1e154 it underflows to 0 and the information is singular).
    if (!(sigmas[k] >= 1e-150 && sigmas[k] <= 1e150)) {
      return bad(std::string("sigmas[") + std::to_string(k) + "] (" + kNames[k] + ")",
                 sigmas[k],
                 "must be in [1e-150, 1e150]");
    }
  }
  return Status::Ok();
}

SphereInstance GenerateSphereInstance(const SphereOptions& options) {
  const Status valid = options.Validate();
  RISE_CHECK(valid.ok()) << valid.message();
  const int n = options.steps * options.slices;
  SphereInstance instance;
  instance.ground_truth.reserve(n);
  PoseGraph& graph = instance.graph;
  graph.poses.reserve(n);
  graph.edges.reserve(options.loop_closures ? 2 * n : n);
  Generator generator(options);

  double alpha = std::atan(options.start_radius / options.radius);
  const double d_alpha = (kPi - 2.0 * alpha) / n;
  double phi = 0.0;
  const double d_phi = 2.0 * kPi / options.steps;
  int pose_id = 0;
  for (int i = 0; i < options.slices; ++i) {
    for (int j = 0; j < options.steps; ++j) {
      const double r = options.radius * std::sin(alpha);
      double h = std::sqrt(std::max(0.0, options.radius * options.radius - r * r));
      if (i < options.slices / 2) h = -h;  // lower half of the sphere
      const double x = r * std::cos(phi);
      const double y = r * std::sin(phi);
      const double z = -(options.radius + h);
      instance.ground_truth.push_back(ToArray(PoseFromXyzYpr(x, y, z, phi + kPi / 2.0, 0.0, alpha)));
      if (pose_id == 0) {
        // The initial estimate starts at the true pose 0 ...
        graph.poses.push_back(instance.ground_truth[0]);
      } else {
        graph.edges.push_back(generator.Measure(pose_id - 1, pose_id, instance.ground_truth));
        // ... and integrates the noisy odometry.
        graph.poses.push_back(
            ToArray(Se3Compose(ToVector(graph.poses.back()), ToVector(graph.edges.back().measurement))));
        if (options.loop_closures && pose_id >= options.steps) {
          graph.edges.push_back(generator.Measure(pose_id - options.steps, pose_id, instance.ground_truth));
        }
      }
      alpha += d_alpha;
      phi += d_phi;
      ++pose_id;
    }
  }

  graph.has_initial_poses = true;
  return instance;
}

}  // namespace rise
