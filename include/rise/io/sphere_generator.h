// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_IO_SPHERE_GENERATOR_H_
#define RISE_IO_SPHERE_GENERATOR_H_

#include <array>
#include <cstdint>
#include <vector>

#include "rise/core/status.h"
#include "rise/io/pose_graph.h"

namespace rise {

// The paper's Sec. VI test problem: a random instance of sphere2500, made the
// way iSAM 1.6's generateSpheresICRA2012.cpp makes them (same geometry, edge
// order, noise model and information), with rise's own random stream.
struct SphereOptions {
  int steps = 50;             // poses per turn around the sphere.
  int slices = 50;            // turns; steps * slices poses in all.
  double radius = 50.0;       // sphere radius.
  double start_radius = 2.0;  // horizontal radius of the first turn.
  // Noise sigmas in iSAM's Pose3d vector order (x, y, z, yaw, pitch, roll):
  // translations in sphere units, angles in radians. The edges' square-root
  // information is diag(1 / sigma).
  std::array<double, 6> sigmas = {0.1, 0.1, 0.1, 0.04, 0.04, 0.04};
  bool loop_closures = true;  // an edge to the pose one turn back (pose_id - steps).
  bool noise = true;          // false: measurements are the exact relative poses.
  // Instance seed: std::mt19937_64 with std::normal_distribution, so an
  // instance is the same on every run with one standard library (libstdc++);
  // the numbers differ from iSAM's boost::minstd_rand(27) stream, whose
  // instances are therefore not reproduced one by one.
  std::uint64_t seed = 0;

  // OK, or names field, value and rule: "SphereOptions::steps = 0: must be >= 1".
  Status Validate() const;
};

struct SphereInstance {
  // poses: the initial estimate, noisy odometry integrated from the
  // ground-truth pose 0 (has_initial_poses = true). Edges in iSAM's order: for
  // each pose k > 0, the odometry edge k-1 -> k, then (if k >= steps and
  // loop_closures) the loop closure k-steps -> k.
  PoseGraph graph;
  std::vector<std::array<double, 6>> ground_truth;  // (w, t) per pose.
};

// Poses spiral from the bottom of the sphere to its top, steps per turn:
// with alpha_0 = atan(start_radius / radius), d_alpha = (pi - 2 alpha_0) / n,
// d_phi = 2 pi / steps, pose k on turn i has alpha = alpha_0 + k d_alpha,
// phi = k d_phi, r = radius sin(alpha), h = radius |cos(alpha)| (negated on the
// lower half, i < slices / 2), position (r cos phi, r sin phi, -(radius + h))
// and R = Rz(phi + pi/2) Ry(0) Rx(alpha), the vehicle's z axis along the
// sphere normal. An edge's measurement is T_a^-1 T_b as (x, y, z, yaw, pitch,
// roll) plus independent N(0, sigma^2) noise on each of those six numbers,
// drawn in that order, then converted back to a rotation. The original loops
// "for i < steps, for j < slices" and tests i < slices / 2; rise loops over
// turns (slices) outside, poses (steps) inside, which is the same sequence
// when steps == slices (the paper's 50 x 50) and the consistent geometry
// otherwise. Invalid options are a bug (RISE_CHECK): validate user input
// first. Cost O(steps * slices).
SphereInstance GenerateSphereInstance(const SphereOptions& options);

}  // namespace rise

#endif  // RISE_IO_SPHERE_GENERATOR_H_
