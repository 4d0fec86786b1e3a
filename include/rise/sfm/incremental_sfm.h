// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_SFM_INCREMENTAL_SFM_H_
#define RISE_SFM_INCREMENTAL_SFM_H_

#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "rise/core/se3.h"
#include "rise/core/status.h"
#include "rise/model/robust_kernel.h"
#include "rise/online/feeds.h"
#include "rise/sfm/calibration.h"
#include "rise/sfm/features.h"
#include "rise/sfm/image.h"
#include "rise/sfm/tracks.h"
#include "rise/solve/incremental.h"
#include "rise/solve/summary.h"

namespace rise {

namespace internal {
class SfmInspector;
class SfmTestHooks;
}

// Which intrinsics RISE estimates, shared by all views of one camera; the
// rest stay at the calibration (or guess). kFocal keeps fy / fx.
enum class IntrinsicsRefinement { kNone, kFocal, kFocalRadial /* f and k1, COLMAP's SIMPLE_RADIAL */ };
const char* IntrinsicsRefinementName(IntrinsicsRefinement r);
// "none" | "focal" | "radial"; InvalidArgument naming the value otherwise.
Result<IntrinsicsRefinement> ParseIntrinsicsRefinement(const std::string& name);

// The defaults are the measured ones: the online BA settings of
// OnlineRunOptions (rise/online/feeds.h), which `rise bal --solver rise` runs too.
struct SfmOptions {
  FeatureOptions features;
  MatchOptions matching;
  VerifyOptions verify;
  int window = 8;  // each new view is matched against this many previous views.
  // Loop detection: each new view is also matched against up to
  // loop_candidates registered views older than the window that share at
  // least loop_min_shared of a sample of loop_sample of its descriptors
  // (Lowe's ratio test in their FLANN indices; 32 older views at most,
  // evenly spaced), so a sequence that returns to a place matches the views
  // that saw it first. Unrelated views share about 0.05 (KITTI). 0: off.
  int loop_candidates = 2;
  double loop_min_shared = 0.15;
  int loop_sample = 100;
  IntrinsicsRefinement refine_intrinsics = IntrinsicsRefinement::kNone;
  // Reprojection factors' kernel, scale in pixels (pseudo-Huber by default).
  RobustKernel kernel = OnlineRunOptions().kernel;
  // The first pair: enough verified matches and a median triangulation angle
  // of its inliers above this (a short baseline fixes depth badly).
  int init_min_inliers = 50;
  double init_min_angle_deg = 2.0;
  int pnp_min_inliers = 20;          // a view registers with at least this many PnP inliers,
  int pnp_min_confirmed_inliers = 10;  // or this many when an essential matrix with a registered view gives its rotation.
  // A view with too few points for PnP (a turn onto new ground) takes its
  // relative pose from an essential matrix with a registered view (at least
  // init_min_inliers inliers, median parallax relative_min_angle_deg), the
  // baseline's length from the points it sees.
  bool relative_registration = true;
  double relative_min_angle_deg = 1.0;
  // A new point needs two rays this far apart, and one whose rays an update
  // brings closer leaves the solver (with remove_outliers). COLMAP's
  // tri_min_angle and filter_min_tri_angle; 1.5 rather than 1 cut KITTI's
  // centre error by a tenth (docs/benchmarks.md).
  double min_angle_deg = 1.5;
  double max_error_px = 4.0;         // triangulation inlier threshold; larger errors are filtered.
  // PnP's RANSAC threshold, and how far from its projection a keypoint of
  // the view just registered may be to join a point that exists (PnP
  // inliers, tracks extended into it, guided matching's radius): the update
  // then moves the view, and what still reprojects above max_error_px leaves
  // (with remove_outliers; without it, or when below, max_error_px).
  // COLMAP's abs_pose_max_error: admit loosely, filter strictly. Keypoints
  // of other views join within max_error_px (complete_max_reproj_error).
  double admit_max_error_px = 12.0;
  // After each update, observations of what it moved that reproject worse
  // than max_error_px (or behind their camera) leave the solver
  // (IncrementalSolver::RemoveFactor); a point left with one, or with rays
  // under min_angle_deg apart, goes too. Its keypoints may rejoin later
  // when they reproject well again.
  bool remove_outliers = true;
  // After a view registers, map points it does not observe yet are projected
  // into it and take the keypoint within admit_max_error_px whose descriptor is
  // their last observation's nearest neighbour in the view (Lowe's ratio),
  // so tracks continue past the matching window (COLMAP's track completion).
  bool guided_matching = true;
  // At Finish, points whose tracks and observations span two images leave
  // the solver before the final rounds (COLMAP's tri_ignore_two_view_tracks,
  // on there by default: the model keeps the tracks more than one pair of
  // views confirms). Online they stay: the next views register and continue
  // tracks on them.
  bool ignore_two_view_tracks = true;
  // RISE with online BA's defaults: the Schur-structured factor, fluid
  // relinearization, IRLS, Jacobian-scaled trust region from 1e4, regularization 1e-4.
  IncrementalOptions incremental;
  // After the last view, at most this many batch dog-leg iterations in rounds
  // of final_round_iterations with re-triangulation between them
  // (IncrementalSolver's RefineInRounds), stopping by the batch rules
  // (relative decrease < final_tolerance), with regularization final_regularization.
  int final_relinearizations = OnlineRunOptions().final_relinearizations;
  int final_round_iterations = OnlineRunOptions().final_round_iterations;
  double final_tolerance = OnlineRunOptions().final_tolerance;
  double final_regularization = OnlineRunOptions().final_regularization;
  // Then, with a robust kernel and remove_outliers, the same rounds in
  // least squares over the observations kept (COLMAP's global BA has no
  // loss): the fit the model's RMS measures.
  bool final_least_squares = true;
  bool final_batch = false;          // then a batch dog-leg polish over the filtered observations.
  // Before every update, as SolveBalOnline does (rise/online/feeds.h): a point
  // moves only where that lowers its objective by retriangulate_min_gain, and
  // is tried only above retriangulate_min_objective per observation.
  bool retriangulate = OnlineRunOptions().retriangulate;
  double retriangulate_min_gain = OnlineRunOptions().retriangulate_min_gain;
  double retriangulate_min_objective = OnlineRunOptions().retriangulate_min_objective;
  // OK, or InvalidArgument naming the first bad field.
  Status Validate() const;
};

// What happened to one view; the run's progress line.
struct SfmViewReport {
  int view = 0;              // 0-based, in input order.
  std::string name;
  bool skipped = false;      // unreadable, blank or too small: never used.
  std::string message;       // why skipped, or how registered.
  int features = 0;
  int matches = 0;           // verified inliers against the previous views (window and loop).
  std::vector<int> loop_views;  // views older than the window it was matched with (SfmOptions::loop_candidates).
  bool registered = false;   // registered now (as one of the first pair, or by PnP).
  std::vector<int> late;     // earlier views registered in this step (they failed before).
  int registered_views = 0;  // so far.
  int points = 0;            // 3-D points so far (with two or more observations).
  int observations = 0;      // reprojection factors in the solver so far.
  int observations_removed = 0;  // by this view's update (SfmOptions::remove_outliers).
  int observations_guided = 0;   // found by projecting map points (SfmOptions::guided_matching).
  int points_merged = 0;         // merged into another point their track met (COLMAP's MergeTracks).
  double rms_px = 0.0;       // RMS reprojection error over every observation at the estimate.
  double time_features_s = 0.0, time_matching_s = 0.0, time_registration_s = 0.0, time_update_s = 0.0;
  UpdateSummary update;      // the RISE update run for this view (update.update == 0: none).
};

// The estimate, with observations above max_error_px filtered out.
struct SfmReconstruction {
  struct Camera {
    PinholeIntrinsics intrinsics = PinholeIntrinsics::Zero();
    int width = 0, height = 0;
  };
  // A view of the input (registered or not); named apart from rise::Image, its pixels.
  struct View {
    std::string name;
    int camera = 0;
    bool registered = false;
    Vector6d cam_from_world = Vector6d::Zero();  // (w, t), X_cam = R X + t.
    std::vector<Eigen::Vector2d> keypoints;      // OpenCV pixels of the given image.
  };
  struct Observation {
    int image = 0, keypoint = 0;  // index in views, and in that view's keypoints.
    double error_px = 0.0;
  };
  struct Point {
    Eigen::Vector3d X = Eigen::Vector3d::Zero();
    std::array<std::uint8_t, 3> rgb{{0, 0, 0}};
    std::vector<Observation> observations;
  };
  std::vector<Camera> cameras;
  std::vector<View> views;
  std::vector<Point> points;
};

// Incremental SfM: each view is detected, matched against the previous
// `window` views, registered (first pair by essential matrix, then PnP
// RANSAC against the tracks' points), new tracks are triangulated, and RISE
// runs one update, so the estimate is current after every view. Views that
// fail to register are retried after every later registration.
class IncrementalSfm {
 public:
  // Invalid options never abort: status() says why, every view is skipped
  // with that message and Finish() returns a kFailure Summary.
  explicit IncrementalSfm(const SfmOptions& options);
  ~IncrementalSfm();
  IncrementalSfm(const IncrementalSfm&) = delete;
  IncrementalSfm& operator=(const IncrementalSfm&) = delete;

  // A known calibration for every view of the given size (set before the
  // first view); otherwise each image size gets GuessIntrinsics.
  void SetCalibration(const CameraCalibration& calibration);
  // The next view (features detected here, on the caller's thread). A view
  // that cannot be used (empty, too small, invalid Image) is reported, never fatal.
  SfmViewReport AddView(const std::string& name, const Image& image);
  // The same with its features already detected (DetectFeatures with
  // options().features), e.g. on another thread while the previous view
  // was registered; a failed detection is reported and skipped. Without a
  // calibration, a focal length from the image's EXIF (ExifFocalLengthPx;
  // 0: none) is the first guess for the camera of its size.
  SfmViewReport AddView(const std::string& name, Result<ViewFeatures> features, double features_time_s,
                        double exif_focal_px = 0.0);
  // A view whose file could not be read (reported and kept in the numbering).
  SfmViewReport SkipView(const std::string& name, const std::string& reason);
  // Final relinearizations (and the batch polish): call once after the last view.
  Summary Finish();

  SfmReconstruction Reconstruction() const;
  int num_registered() const;
  int two_view_points_removed() const;  // by Finish (SfmOptions::ignore_two_view_tracks).
  bool initialized() const;
  const SfmOptions& options() const;
  const Status& status() const;  // SfmOptions::Validate() of the options given.
  const IncrementalSolver& solver() const;

 private:
  friend class internal::SfmInspector;
  friend class internal::SfmTestHooks;
  struct State;
  std::unique_ptr<State> state_;
};

}  // namespace rise

#endif  // RISE_SFM_INCREMENTAL_SFM_H_
