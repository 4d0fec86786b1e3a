// SPDX-License-Identifier: BSD-3-Clause
// IncrementalSfm: each view in turn is matched (two_view.cc), registered
// (registration.cc) into the scene (scene.cc, cameras.cc), and RISE runs one
// update; Finish() refines in batch rounds (retriangulation.cc between them)
// and optionally polishes (batch_polish.cc).
#include "rise/sfm/incremental_sfm.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <optional>
#include <set>
#include <utility>

#include <Eigen/Core>

#include "rise/core/check.h"
#include "rise/core/timer.h"
#include "rise/solve/batch_solvers.h"

#include "batch_polish.h"
#include "incremental_sfm_inspector.h"
#include "registration.h"
#include "retriangulation.h"
#include "scene.h"
#include "two_view.h"

namespace rise {

const char* IntrinsicsRefinementName(IntrinsicsRefinement r) {
  switch (r) {
    case IntrinsicsRefinement::kNone: return "none";
    case IntrinsicsRefinement::kFocal: return "focal";
    case IntrinsicsRefinement::kFocalRadial: return "radial";
  }
  return "?";
}

Result<IntrinsicsRefinement> ParseIntrinsicsRefinement(const std::string& name) {
  for (IntrinsicsRefinement r :
       {IntrinsicsRefinement::kNone, IntrinsicsRefinement::kFocal, IntrinsicsRefinement::kFocalRadial}) {
    if (name == IntrinsicsRefinementName(r)) return r;
  }
  return Status::InvalidArgument("intrinsics refinement '" + name + "': expected none, focal or radial");
}

Status SfmOptions::Validate() const {
  if (Status s = features.Validate(); !s.ok()) return s;
  if (Status s = kernel.Validate(); !s.ok()) return s;
  if (Status s = incremental.Validate(); !s.ok()) return s;
  if (window < 1) return Status::InvalidArgument("window " + std::to_string(window) + ": must be >= 1");
  if (loop_candidates < 0) return Status::InvalidArgument("loop_candidates: must be >= 0");
  if (!(loop_min_shared > 0.0 && loop_min_shared <= 1.0)) {
    return Status::InvalidArgument("loop_min_shared " + std::to_string(loop_min_shared) + ": must be in (0, 1]");
  }
  if (loop_sample < 1) return Status::InvalidArgument("loop_sample: must be >= 1");
  if (!(matching.ratio > 0.0 && matching.ratio <= 1.0)) {
    return Status::InvalidArgument("ratio " + std::to_string(matching.ratio) + ": must be in (0, 1]");
  }
  if (!(max_error_px > 0.0)) return Status::InvalidArgument("max_error_px: must be > 0");
  if (!(admit_max_error_px > 0.0 && std::isfinite(admit_max_error_px))) {
    return Status::InvalidArgument("admit_max_error_px " + std::to_string(admit_max_error_px) +
                                   ": must be finite and > 0");
  }
  for (const auto& [name, deg] : {std::pair<const char*, double>{"min_angle_deg", min_angle_deg},
                                   {"relative_min_angle_deg", relative_min_angle_deg},
                                   {"init_min_angle_deg", init_min_angle_deg}}) {
    if (!(deg >= 0.0 && deg < 90.0)) {
      return Status::InvalidArgument(std::string(name) + " " + std::to_string(deg) + ": must be in [0, 90)");
    }
  }
  if (init_min_inliers < 8) return Status::InvalidArgument("init_min_inliers: must be >= 8");
  if (pnp_min_inliers < 6) return Status::InvalidArgument("pnp_min_inliers: must be >= 6");
  if (pnp_min_confirmed_inliers < 6) return Status::InvalidArgument("pnp_min_confirmed_inliers: must be >= 6");
  if (final_relinearizations < 0) return Status::InvalidArgument("final_relinearizations: must be >= 0");
  if (!(final_tolerance >= 0.0 && final_tolerance < 1.0)) {
    return Status::InvalidArgument("final_tolerance " + std::to_string(final_tolerance) + ": must be in [0, 1)");
  }
  if (!(final_regularization >= 0.0 && final_regularization < 1.0)) {
    return Status::InvalidArgument("final_regularization " + std::to_string(final_regularization) +
                                   ": must be in [0, 1)");
  }
  if (final_round_iterations < 1) return Status::InvalidArgument("final_round_iterations: must be >= 1");
  return Status::Ok();
}

struct IncrementalSfm::State {
  explicit State(const SfmOptions& options) : o(options), status(o.Validate()), scene(o) {}

  SfmOptions o;
  Status status;  // of o: invalid options refuse every view.
  internal::Scene scene;
  std::vector<internal::ViewPair> pairs;
  internal::Retriangulator retriangulator;
  bool initialized = false;
  int two_view_points_removed = 0;
  bool polished = false;
  SfmReconstruction polished_result;
  // Per view, the latest attempt of each strategy (SfmInspector's, for tests).
  std::vector<std::optional<internal::PnpRegistration>> last_pnp;
  std::vector<std::optional<internal::RelativeRegistration>> last_relative;

  int Retriangulate() { return retriangulator.Run(o, &scene); }

  // Every attempt goes through these two, so the record above misses none.
  internal::PnpRegistration RegisterByPnp(int view) {
    internal::PnpRegistration r = internal::RegisterByPnp(view, pairs, o, &scene);
    if (last_pnp.size() <= static_cast<size_t>(view)) last_pnp.resize(view + 1);
    last_pnp[view] = r;
    return r;
  }
  internal::RelativeRegistration RegisterRelative(int view) {
    internal::RelativeRegistration r = internal::RegisterRelative(view, pairs, o, &scene);
    if (last_relative.size() <= static_cast<size_t>(view)) last_relative.resize(view + 1);
    last_relative[view] = r;
    return r;
  }

  // The run's counts so far.
  void Fill(SfmViewReport* r) const {
    r->registered_views = scene.num_registered();
    r->points = scene.num_points();
    r->observations = scene.num_observations();
    r->rms_px = scene.RmsError();
  }
};

IncrementalSfm::IncrementalSfm(const SfmOptions& options) : state_(std::make_unique<State>(options)) {}

IncrementalSfm::~IncrementalSfm() = default;

void IncrementalSfm::SetCalibration(const CameraCalibration& calibration) {
  RISE_CHECK(state_->scene.views.empty()) << "IncrementalSfm::SetCalibration after the first view";
  state_->scene.cameras.SetCalibration(calibration);
}

SfmViewReport IncrementalSfm::SkipView(const std::string& name, const std::string& reason) {
  State& st = *state_;
  SfmViewReport r;
  r.view = static_cast<int>(st.scene.views.size());
  r.name = name;
  r.skipped = true;
  r.message = reason;
  internal::View v;
  v.name = name;
  st.scene.views.push_back(std::move(v));
  st.Fill(&r);
  return r;
}

SfmViewReport IncrementalSfm::AddView(const std::string& name, const Image& image) {
  if (!state_->status.ok()) return AddView(name, state_->status, 0.0);
  Timer t_features;
  Result<ViewFeatures> features = DetectFeatures(image, state_->o.features);
  return AddView(name, std::move(features), t_features.ElapsedSeconds());
}

SfmViewReport IncrementalSfm::AddView(const std::string& name,
                                      Result<ViewFeatures> features,
                                      double features_time_s,
                                      double exif_focal_px) {
  State& st = *state_;
  internal::Scene& scene = st.scene;
  if (!st.status.ok()) return SkipView(name, "invalid options: " + st.status.message());
  if (!features.ok()) return SkipView(name, features.status().message());
  std::string error;
  const int camera = scene.cameras.CameraFor(features->width, features->height, exif_focal_px, &error);
  if (camera < 0) return SkipView(name, error);
  if (features->keypoints.size() < 8) {
    return SkipView(name, "too few features (" + std::to_string(features->keypoints.size()) + ")");
  }

  const int view = static_cast<int>(scene.views.size());
  {
    internal::View v;
    v.name = name;
    v.usable = true;
    v.features = std::move(*features);
    v.index = std::make_unique<FeatureIndex>(v.features);
    v.camera = camera;
    v.point_of.assign(v.features.keypoints.size(), -1);
    scene.views.push_back(std::move(v));
  }
  SfmViewReport r;
  r.view = view;
  r.name = name;
  r.features = static_cast<int>(scene.views[view].features.keypoints.size());
  r.time_features_s = features_time_s;

  Timer t_matching;
  r.matches = internal::MatchAgainstWindow(view, st.o, &scene, &st.pairs, &r.loop_views);
  scene.RebuildTracks();
  r.time_matching_s = t_matching.ElapsedSeconds();

  if (scene.solver.failed()) {
    r.message = "not registered: the solver stopped (" + scene.solver.summary().message + ")";
    st.Fill(&r);
    return r;
  }
  Timer t_reg;
  const int guided_before = scene.guided_observations;
  const int merged_before = scene.merged_points;
  if (st.initialized && st.o.retriangulate) st.Retriangulate();
  bool staged = false;
  if (!st.initialized) {
    const internal::InitialPair pair = internal::InitializeFromBestPair(st.pairs, st.o, &scene);
    st.initialized = pair.found;
    staged = pair.found;
    if (pair.found) r.registered = scene.views[view].registered;
    r.message = internal::Message(pair, view);
  } else if (const internal::PnpRegistration pnp = st.RegisterByPnp(view); pnp.registered()) {
    staged = true;
    r.registered = true;
    r.message = internal::Message(pnp);
  } else if (const internal::RelativeRegistration relative = st.RegisterRelative(view); relative.registered()) {
    staged = true;
    r.registered = true;
    r.message = internal::Message(relative);
  } else {
    r.message = internal::NotRegisteredMessage(pnp, relative);
  }
  if (staged) {
    // Earlier views that failed may register against the new points; by
    // PnP first, and by a relative pose only when no view can.
    auto retry = [&](int v) {
      if (v == view) {
        r.registered = true;
      } else {
        r.late.push_back(v);
      }
    };
    auto unregistered = [&](int v) { return scene.views[v].usable && !scene.views[v].registered; };
    for (bool again = true; again;) {
      again = false;
      for (int v = 0; v <= view; ++v) {
        if (unregistered(v) && st.RegisterByPnp(v).registered()) retry(v), again = true;
      }
      for (int v = 0; v <= view && !again; ++v) {
        if (unregistered(v) && st.RegisterRelative(v).registered()) retry(v), again = true;
      }
    }
  }
  r.time_registration_s = t_reg.ElapsedSeconds();
  r.observations_guided = scene.guided_observations - guided_before;
  r.points_merged = scene.merged_points - merged_before;
  if (staged) {
    const int before = static_cast<int>(scene.solver.updates().size());
    r.update = scene.solver.Update();
    r.time_update_s = r.update.time_s;
    if (r.update.failed) {
      r.message += "; RISE update failed: " + r.update.message;
    } else if (st.o.remove_outliers) {
      Timer t_outliers;
      r.observations_removed = scene.RemoveOutliers(before);
      r.time_update_s += t_outliers.ElapsedSeconds();
    }
  }
  st.Fill(&r);
  return r;
}

Summary IncrementalSfm::Finish() {
  State& st = *state_;
  IncrementalSolver& solver = st.scene.solver;
  if (!st.status.ok()) {
    Summary failed;
    failed.method = "rise sfm";
    failed.message = "invalid options: " + st.status.message();
    return failed;
  }
  if (!st.initialized || solver.failed()) return solver.summary();
  // Rounds of batch dog-leg iterations (Schur, the batch stopping rules),
  // re-triangulating, taking out what now reprojects above max_error_px and
  // completing tracks where their free keypoints now reproject within it
  // between rounds (COLMAP's global BA: filter, complete and merge, refine
  // again) until that changes nothing.
  DogLegOptions final_options;
  final_options.settings.num_threads = st.o.incremental.num_threads;
  final_options.settings.stop.max_iterations = st.o.final_relinearizations;
  final_options.settings.stop.function_tolerance = st.o.final_tolerance;
  final_options.settings.regularization = st.o.final_regularization;
  if (st.o.ignore_two_view_tracks) st.two_view_points_removed = st.scene.RemoveTwoViewPoints();
  if (st.o.retriangulate) st.Retriangulate();
  const std::function<int()> between_rounds = [&st] {
    int changed = st.o.retriangulate ? st.Retriangulate() : 0;
    // A batch round moves every variable: every point is looked at.
    if (st.o.remove_outliers) changed += st.scene.RemoveOutliers(/*since=*/-1);
    // Completion only: a track left without a point here is one the filter
    // or ignore_two_view_tracks took out.
    changed += st.scene.ExtendTracks(/*new_view=*/-1, /*create_points=*/false);
    return changed;
  };
  const RefinementRounds rounds =
      RefineInRounds(&solver, final_options, st.o.final_round_iterations, between_rounds);
  bool converged = rounds.converged;
  int least_squares_iterations = 0;
  // Only where the filter keeps the solver's observations inliers: with
  // keep_outliers, least squares would let them pull the fit.
  const bool least_squares = st.o.final_least_squares && st.o.remove_outliers &&
                             st.o.kernel.type != LossType::kNone && !solver.failed();
  if (least_squares) {
    // The observations are inliers now: their least-squares fit, which is
    // what the model's RMS measures (a robust kernel leaves its 2-4 px
    // observations where they are), filtered and completed between rounds
    // as above.
    size_t least_squares_from = 0;
    auto to_least_squares = [&st, &solver, &least_squares_from] {
      for (; least_squares_from < st.scene.observations.size(); ++least_squares_from) {
        const internal::Observation& ob = st.scene.observations[least_squares_from];
        if (!ob.removed) solver.mutable_problem()->set_kernel(ob.factor, RobustKernel());
      }
    };
    to_least_squares();
    const std::function<int()> filter = [&st, &to_least_squares] {
      int changed = st.scene.RemoveOutliers(/*since=*/-1);
      changed += st.scene.ExtendTracks(/*new_view=*/-1, /*create_points=*/false);
      to_least_squares();
      return changed;
    };
    const RefinementRounds polish = RefineInRounds(&solver, final_options, st.o.final_round_iterations, filter);
    least_squares_iterations = polish.iterations;
    converged = converged && polish.converged;
  }
  Summary summary = solver.summary();
  if (converged) summary.termination = TerminationType::kConverged;
  if (least_squares) {
    summary.message += "; least squares over the inliers: " + std::to_string(least_squares_iterations) + " iterations";
  }
  if (st.o.final_batch) {
    SfmReconstruction rec = Reconstruction();
    // The loss the final rounds ended with.
    const Summary batch = internal::PolishReconstruction(least_squares ? RobustKernel() : st.o.kernel, &rec);
    if (batch.IsSolutionUsable()) {
      st.polished_result = std::move(rec);
      st.polished = true;
      summary.message += "; batch dog-leg polish: " + batch.BriefReport();
    } else {
      summary.warnings.push_back("batch dog-leg polish failed (" + batch.message + "); the RISE estimate is kept");
    }
  }
  return summary;
}

SfmReconstruction IncrementalSfm::Reconstruction() const {
  const State& st = *state_;
  const internal::Scene& scene = st.scene;
  if (st.polished) return st.polished_result;
  SfmReconstruction rec;
  for (int c = 0; c < scene.cameras.size(); ++c) {
    SfmReconstruction::Camera out;
    out.intrinsics = scene.cameras.Intrinsics(c, scene.solver.problem());
    out.width = scene.cameras.calibration(c).image_width;
    out.height = scene.cameras.calibration(c).image_height;
    rec.cameras.push_back(out);
  }
  for (const internal::View& v : scene.views) {
    SfmReconstruction::View im;
    im.name = v.name;
    im.camera = std::max(v.camera, 0);
    im.registered = v.registered;
    if (v.registered) im.cam_from_world = Eigen::Map<const Vector6d>(scene.solver.problem().values(v.pose_var));
    im.keypoints = v.features.keypoints;
    rec.views.push_back(std::move(im));
  }
  for (const internal::Point& p : scene.points) {
    SfmReconstruction::Point out;
    out.X = Eigen::Map<const Eigen::Vector3d>(scene.solver.problem().values(p.var));
    out.rgb = p.rgb;
    for (const FeatureRef& f : p.observations) {
      const double e = scene.ErrorIn(f.image, out.X, f.feature);
      if (e >= 0.0 && e <= st.o.max_error_px) out.observations.push_back({f.image, f.feature, e});
    }
    if (out.observations.size() >= 2) rec.points.push_back(std::move(out));
  }
  return rec;
}

int IncrementalSfm::num_registered() const { return state_->scene.num_registered(); }

int IncrementalSfm::two_view_points_removed() const { return state_->two_view_points_removed; }

bool IncrementalSfm::initialized() const { return state_->initialized; }

const SfmOptions& IncrementalSfm::options() const { return state_->o; }
const Status& IncrementalSfm::status() const { return state_->status; }

const IncrementalSolver& IncrementalSfm::solver() const { return state_->scene.solver; }

namespace internal {

const PnpRegistration* SfmInspector::last_pnp(int view) const {
  const auto& all = sfm_.state_->last_pnp;
  return view >= 0 && static_cast<size_t>(view) < all.size() && all[view] ? &*all[view] : nullptr;
}

const RelativeRegistration* SfmInspector::last_relative(int view) const {
  const auto& all = sfm_.state_->last_relative;
  return view >= 0 && static_cast<size_t>(view) < all.size() && all[view] ? &*all[view] : nullptr;
}

int SfmInspector::two_view_points() const {
  const Scene& scene = sfm_.state_->scene;
  int n = 0;
  for (int p = 0; p < static_cast<int>(scene.points.size()); ++p) n += scene.IsTwoViewPoint(p) ? 1 : 0;
  return n;
}

int SfmInspector::completable_observations() const {
  const Scene& scene = sfm_.state_->scene;
  std::set<std::pair<int, int>> completable;  // (image, keypoint): a split component may repeat its track's.
  auto count = [&](int point, const Track& track) {
    for (const FeatureRef& f : scene.Completions(point, track, /*new_view=*/-1)) completable.emplace(f.image, f.feature);
  };
  for (size_t t = 0; t < scene.tracks.tracks.size(); ++t) {
    const Track& track = scene.tracks.tracks[t];
    bool conflict = false;
    const int point = scene.PointOfTrack(track, &conflict);
    if (point < 0 || conflict) continue;
    count(point, track);
    const int split = scene.tracks.component[t];
    if (split >= 0) count(point, scene.tracks.split_components[split]);
  }
  return static_cast<int>(completable.size());
}

void SfmTestHooks::SetMatchFilter(std::function<void(int, int, FeatureMatches*)> filter) {
  sfm_.state_->scene.match_filter = std::move(filter);
}

}  // namespace internal

}  // namespace rise
