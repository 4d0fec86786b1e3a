// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_SFM_SYNTHETIC_SEQUENCE_H_
#define RISE_SFM_SYNTHETIC_SEQUENCE_H_

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "rise/core/se3.h"
#include "rise/core/status.h"
#include "rise/model/pinhole_reprojection_factor.h"
#include "rise/sfm/image.h"

namespace rise {

// The scene, in metres, world z up: a unit box [-0.5, 0.5]^2 x [0, 1] on a
// ground plane z = 0 (|x|, |y| <= 6) before a back wall y = 3 (|x| <= 6,
// 0 <= z <= 4), each face covered with its own seeded random texture of grey
// blobs (1 cm texels, blobs 3-20 texels), the sky a flat grey. Cameras look at
// the box centre (0, 0, 0.5) from an arc of radius `radius_m` around it at
// height `height_m`, swept from -arc_deg / 2 to +arc_deg / 2 about -y
// (Path::kArc), or drive straight past it (Path::kForward).
struct SyntheticSequenceOptions {
  int num_views = 8;
  int width = 640;                 // pixels.
  int height = 480;                // pixels.
  double focal_px = 500.0;         // fx = fy; principal point at the image centre, no distortion.
  double arc_deg = 40.0;           // total sweep of the camera path around the box.
  double radius_m = 4.0;           // camera distance from the box's vertical axis.
  double height_m = 1.2;           // camera height above the ground.
  // kForward instead: the cameras drive straight ahead along +y at
  // x = forward_x_m, height height_m, from y = -radius_m, forward_step_m
  // apart, looking along the path (so the box passes on one side): forward
  // motion, where a sequence's scale drifts (arc_deg is unused).
  enum class Path { kArc, kForward };
  Path path = Path::kArc;
  double forward_x_m = 1.2;
  double forward_step_m = 0.3;
  uint32_t seed = 1;               // textures; the same seed gives the same bytes.
  int supersampling = 2;           // s x s rays per pixel (box filter), against aliasing at edges.
  int num_threads = 1;             // rendering only; the bytes do not depend on it.
  // Pure red (BGR 0, 0, 255) discs painted on whatever surface lies within
  // marker_radius_m (3-D distance) of each point: known 3-D points to find in
  // the images. Textures are grey, so a pixel's R - G is 255 x its coverage.
  std::vector<Eigen::Vector3d> markers;
  double marker_radius_m = 0.02;
  // OK, or names the field, its value and the rule.
  Status Validate() const;
};

// The rendered views and their ground truth.
struct SyntheticSequence {
  PinholeIntrinsics intrinsics = PinholeIntrinsics::Zero();  // OpenCV pixel convention, no distortion.
  int width = 0, height = 0;
  std::vector<std::string> names;         // "view_000.png", ...
  std::vector<Vector6d> cam_from_world;   // Manifold::kSe3 blocks (w, t): X_cam = R X + t, z forward, y down.
  std::vector<Image> images;              // 3 channels, BGR; IncrementalSfm::AddView takes them as they are.
};

// Renders the sequence by ray casting every (sub)pixel against the planes and
// the box (nearest hit wins, so occlusion is exact), sampling the hit face's
// texture bilinearly. Deterministic for given options. Cost about
// num_views * width * height * supersampling^2 ray casts (~0.1 s per 640x480 view).
Result<SyntheticSequence> RenderSyntheticSequence(const SyntheticSequenceOptions& options);

// The camera pose looking from `center` at `target`, world z up, as a
// cam_from_world block (z forward, x right, y down). center != target and the
// view direction not vertical.
Vector6d LookAt(const Eigen::Vector3d& center, const Eigen::Vector3d& target);

// Writes the views as PNG files (names as in the sequence), `calibration.yaml`
// (OpenCV FileStorage, as ReadCalibration reads it) and `ground_truth.json`
// (intrinsics, size, and per view name, cam_from_world (w, t), qvec (qw qx qy
// qz) and centre) into `directory` (which must exist); all files or none.
Status WriteSyntheticSequence(const SyntheticSequence& sequence, const std::filesystem::path& directory);

}  // namespace rise

#endif  // RISE_SFM_SYNTHETIC_SEQUENCE_H_
