// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_IO_SYNTHETIC_BAL_H_
#define RISE_IO_SYNTHETIC_BAL_H_

#include <cstdint>

#include "rise/io/bal.h"

namespace rise {

// A BA scene with known ground truth: cameras on a ring looking at a cloud of
// points, BAL camera model, deterministic for a given seed.
struct SyntheticBalOptions {
  int num_cameras = 12;
  int num_points = 400;
  double pixel_noise = 0.5;         // sigma of the observation noise, px.
  double outlier_fraction = 0.02;   // observations moved by 10-60 px (robust kernels matter).
  double camera_perturbation = 0.02;  // initial rotation (rad) and translation noise (scene units).
  double point_perturbation = 0.05;   // initial point noise (scene units).
  double focal_px = 500.0;
  double k1 = -0.05;  // distortion in normalised-coordinate units (BAL's); |k1|, |k2| <= 1.
  double k2 = 0.01;
  std::uint64_t seed = 1;

  // OK, or names field, value and rule: "SyntheticBalOptions::num_cameras = 1:
  // must be >= 2" (every point must be seen twice). focal_px is capped at 1e4
  // so that enough of the cloud stays in view to find num_points points.
  Status Validate() const;
};

struct SyntheticBal {
  BalProblem truth;    // noise-free cameras and points; observations = exact projections.
  BalProblem problem;  // noisy observations and perturbed initial estimate.
};

// Cameras on a ring of radius 4-6 around a cloud in [-1, 1]^3, each looking
// at the centre; a point is kept when at least two cameras see it in front
// within a 640x480 image (|u| <= 320, 240 px). Observations are sorted by point,
// then camera. Invalid options are a bug (RISE_CHECK): callers taking options
// from users call Validate() first. Cost O(num_cameras * num_points).
SyntheticBal MakeSyntheticBal(const SyntheticBalOptions& options);

}  // namespace rise

#endif  // RISE_IO_SYNTHETIC_BAL_H_
