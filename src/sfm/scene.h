// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_SRC_SFM_SCENE_H_
#define RISE_SRC_SFM_SCENE_H_

#include <algorithm>
#include <array>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "rise/core/se3.h"
#include "rise/sfm/calibration.h"
#include "rise/sfm/features.h"
#include "rise/sfm/incremental_sfm.h"
#include "rise/sfm/tracks.h"
#include "rise/solve/incremental.h"

#include "cameras.h"

namespace rise::internal {

// One input image, in input order (skipped ones too, so ids are input indices).
struct View {
  std::string name;
  bool usable = false;  // has features and a camera; skipped views never are.
  ViewFeatures features;
  std::unique_ptr<FeatureIndex> index;  // built once; matched against up to `window` later views.
  std::vector<Eigen::Vector2d> rays;    // undistorted, per keypoint, under rays_for (see Scene::RaysOf).
  PinholeIntrinsics rays_for = PinholeIntrinsics::Zero();
  int camera = -1;
  bool registered = false;
  int pose_var = -1;
  std::vector<int> point_of;  // per keypoint: its 3-D point, or -1.
};

// A triangulated track: its solver variable and the keypoints observing it
// (one reprojection factor each, at most one per image).
struct Point {
  int var = -1;
  std::vector<FeatureRef> observations;  // in the solver; empty once removed as an outlier.
  std::vector<int> entries;              // per observation: its index in Scene::observations.
  std::array<std::uint8_t, 3> rgb{{0, 0, 0}};
};

// One reprojection factor (the solver also has the first pair's scale factor).
struct Observation {
  int image = 0, keypoint = 0, point = 0;
  int factor = -1;
  bool removed = false;  // taken out of the solver as an outlier.
};

// What the reconstruction knows and where it is estimated: views, cameras,
// feature tracks, 3-D points and their observations, all variables and
// factors living in the IncrementalSolver. Registration decides which views
// join; the scene keeps the bookkeeping consistent (a keypoint observes at
// most one point, a point at most one keypoint per image) and triangulates.
struct Scene {
  explicit Scene(const SfmOptions& options)
      : o(options), solver(options.incremental), cameras(options.refine_intrinsics) {}

  const SfmOptions& o;  // max_error_px, admit_max_error_px, min_angle_deg, kernel (the owner keeps it alive).
  IncrementalSolver solver;
  CameraRegistry cameras;
  std::vector<View> views;
  std::vector<Point> points;
  std::vector<Observation> observations;  // per reprojection factor, in the order added.
  TrackBuilder builder;
  // Tests only (SfmTestHooks): sees each pair's putative matches before
  // verification (views a < b).
  std::function<void(int, int, FeatureMatches*)> match_filter;
  TrackSet tracks;
  std::unordered_map<int64_t, int> track_of;  // (image, feature) -> index in tracks.tracks.

  // The estimated cam_from_world block of a registered view.
  const double* PoseOf(int view) const { return solver.problem().values(views[view].pose_var); }
  PinholeIntrinsics IntrinsicsOf(int view) const { return cameras.Intrinsics(views[view].camera, solver.problem()); }
  // The view's camera calibration with the current intrinsics (what two-view
  // verification should see once RISE has refined them).
  CameraCalibration CalibrationOf(int view) const;
  Eigen::Vector3d PointOf(int point) const {
    return Eigen::Map<const Eigen::Vector3d>(solver.problem().values(points[point].var));
  }
  // Undistorted rays of the view's keypoints under its current intrinsics;
  // cached, recomputed when RISE has moved them.
  const std::vector<Eigen::Vector2d>& RaysOf(int view);

  // Re-chains every match added to `builder` into tracks.
  void RebuildTracks();

  // Pixel error of a world point under a cam_from_world pose of the view;
  // < 0 when behind it.
  double ErrorAt(const double* pose, int view, const Eigen::Vector3d& X, int keypoint) const;
  double ErrorIn(int view, const Eigen::Vector3d& X, int keypoint) const {
    return ErrorAt(PoseOf(view), view, X, keypoint);
  }
  // How far an observation may be from its projection to join a point that
  // exists: the update decides, and the outlier filter is strict. Only
  // max_error_px when nothing takes observations out of the solver.
  double AdmitErrorPx() const {
    return o.remove_outliers ? std::max(o.admit_max_error_px, o.max_error_px) : o.max_error_px;
  }
  // A point has at most one observation per image.
  bool Sees(int point, int image) const;
  // (keypoint, point) for the view's keypoints whose tracks already have a point.
  std::vector<std::pair<int, int>> PointCorrespondences(int view) const;

  // Registers the view at `pose` (cam_from_world): its pose variable, and its
  // camera's intrinsics variable if it is the camera's first registered
  // view. `gauge`: the pose is held constant (the first view).
  void AddPose(int view, const Vector6d& pose, bool gauge);
  // The reprojection factor of a registered view's keypoint on a point.
  void AddObservation(int point, int view, int keypoint);
  // Observations in a just registered view of the points it reprojects well.
  void ObservePoints(int view, const std::vector<std::pair<int, int>>& corr);
  // Guided matching (SfmOptions::guided_matching) into a just registered
  // view: points it does not observe, projected within max_error_px of a
  // free keypoint that is the nearest neighbour of their last observation's
  // descriptor (ratio 0.8 to the second). Returns the observations added.
  int ContinueTracks(int view);
  int guided_observations = 0;  // added by ContinueTracks since the last report.
  // New observations of existing points from their tracks' free keypoints
  // in registered views: one of `new_view` (the view just registered; -1
  // for none) within AdmitErrorPx, any other within max_error_px (COLMAP's
  // abs_pose_max_error and complete_max_reproj_error). A track that meets
  // two points merges them (MergePoints). With `create_points`, tracks of
  // two or more registered views without a point make one. Returns the
  // observations added.
  int ExtendTracks(int new_view, bool create_points);
  // The free keypoints of `track` in registered views that would join
  // `point` (at most one per image, none of an image it has): within
  // AdmitErrorPx in `new_view`, within max_error_px elsewhere.
  std::vector<FeatureRef> Completions(int point, const Track& track, int new_view) const;
  // The point a track's keypoints observe (-1: none); *conflict when they
  // observe two or more.
  int PointOfTrack(const Track& track, bool* conflict) const;
  // Observations of `point` in registered views from the free features of
  // the split component its track came from, where they reproject within
  // max_error_px (COLMAP's CompleteTracks follows correspondences the same way).
  void CompleteFrom(int point, const Track& component);
  // Moves every observation of `gone` to `keep` (their factors are removed
  // and added again on `keep`) when each reprojects within max_error_px of
  // keep's position and no image sees both; false (nothing changed) else.
  bool MergePoints(int keep, int gone);
  int merged_points = 0;  // by MergePoints, since the run began.

  // Takes observations worse than max_error_px (or behind their camera) out
  // of the solver, for points that moved, or whose views moved, in an update
  // after `since` (a count of updates); a point left with one observation
  // loses it too. Returns the observations removed.
  int RemoveOutliers(int since);
  // A point in the solver whose observations and tracks span two images only:
  // no third view checks it (COLMAP's two-view track).
  bool IsTwoViewPoint(int point) const;
  // Takes every two-view point out of the solver (SfmOptions::
  // ignore_two_view_tracks). Returns the points removed.
  int RemoveTwoViewPoints();
  // Removes the point's observations k with out[k] set from the solver.
  // Returns how many.
  int RemoveObservations(int point, const std::vector<char>& out);
  int num_observations() const { return static_cast<int>(observations.size()) - removed_observations; }
  int num_points() const;  // points still in the solver (two or more observations).
  int removed_observations = 0;

  // RMS pixel error over every observation in front of its camera (0: none).
  double RmsError() const;
  int num_registered() const;
};

}  // namespace rise::internal

#endif  // RISE_SRC_SFM_SCENE_H_
