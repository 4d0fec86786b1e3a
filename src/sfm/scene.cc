// SPDX-License-Identifier: BSD-3-Clause
#include "scene.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "rise/core/check.h"
#include "rise/core/triangulation.h"

#include "geometry.h"

namespace rise::internal {
namespace {

int64_t Key(int image, int feature) { return (static_cast<int64_t>(image) << 32) | static_cast<uint32_t>(feature); }

}  // namespace

CameraCalibration Scene::CalibrationOf(int view) const {
  CameraCalibration k = cameras.calibration(views[view].camera);
  k.intrinsics = IntrinsicsOf(view);
  return k;
}

// Rays follow the intrinsics as RISE refines them.
const std::vector<Eigen::Vector2d>& Scene::RaysOf(int view) {
  View& v = views[view];
  const PinholeIntrinsics K = IntrinsicsOf(view);
  if (v.rays.size() != v.features.keypoints.size() || K != v.rays_for) {
    v.rays = UndistortToRays(v.features.keypoints, K);
    v.rays_for = K;
  }
  return v.rays;
}

void Scene::RebuildTracks() {
  tracks = builder.Build();
  track_of.clear();
  for (size_t t = 0; t < tracks.tracks.size(); ++t) {
    for (const FeatureRef& f : tracks.tracks[t].features) track_of[Key(f.image, f.feature)] = static_cast<int>(t);
  }
}

double Scene::ErrorAt(const double* pose, int view, const Eigen::Vector3d& X, int keypoint) const {
  double px[2];
  if (!ProjectPinholeRadTan(pose, IntrinsicsOf(view).data(), X.data(), px, nullptr, nullptr, nullptr)) return -1.0;
  return (Eigen::Vector2d(px[0], px[1]) - views[view].features.keypoints[keypoint]).norm();
}

bool Scene::Sees(int point, int image) const {
  for (const FeatureRef& obs : points[point].observations) {
    if (obs.image == image) return true;
  }
  return false;
}

std::vector<std::pair<int, int>> Scene::PointCorrespondences(int view) const {
  std::vector<std::pair<int, int>> corr;
  const View& v = views[view];
  for (size_t k = 0; k < v.features.keypoints.size(); ++k) {
    const auto it = track_of.find(Key(view, static_cast<int>(k)));
    if (it == track_of.end()) continue;
    int point = -1;
    for (const FeatureRef& f : tracks.tracks[it->second].features) {
      if (views[f.image].point_of[f.feature] >= 0) point = views[f.image].point_of[f.feature];
    }
    if (point >= 0) corr.emplace_back(static_cast<int>(k), point);
  }
  return corr;
}

void Scene::AddPose(int view, const Vector6d& pose, bool gauge) {
  View& v = views[view];
  cameras.AddVariableOnce(v.camera, &solver);
  v.pose_var = solver.AddVariable(Manifold::kSe3, VariableRole::kPose, pose.data(), 6);
  if (gauge) solver.SetConstant(v.pose_var, true);
  v.registered = true;
}

void Scene::AddObservation(int point, int view, int keypoint) {
  View& v = views[view];
  const int f = solver.AddFactor(
      cameras.ObservationFactor(v.camera, v.pose_var, points[point].var, v.features.keypoints[keypoint]), o.kernel);
  observations.push_back({view, keypoint, point, f, false});
  v.point_of[keypoint] = point;
  points[point].observations.push_back({view, keypoint});
  points[point].entries.push_back(static_cast<int>(observations.size()) - 1);
}

int Scene::RemoveOutliers(int since) {
  int removed = 0;
  auto moved = [&](int var) { return solver.last_moved(var) > since; };
  for (size_t i = 0; i < points.size(); ++i) {
    Point& p = points[i];
    if (p.observations.empty()) continue;
    bool visit = moved(p.var);
    for (size_t k = 0; k < p.observations.size() && !visit; ++k) visit = moved(views[p.observations[k].image].pose_var);
    if (!visit) continue;
    const Eigen::Vector3d X = PointOf(static_cast<int>(i));
    std::vector<char> out(p.observations.size(), 0);
    int kept = 0;
    for (size_t k = 0; k < p.observations.size(); ++k) {
      const double e = ErrorIn(p.observations[k].image, X, p.observations[k].feature);
      out[k] = !(e >= 0.0 && e <= o.max_error_px);
      kept += out[k] ? 0 : 1;
    }
    if (kept >= 2) {
      // Rays that an update brought closer than a new point needs pin its
      // depth too weakly: the point goes (COLMAP's FilterPoints,
      // filter_min_tri_angle), and its track may make a point again once a
      // view adds parallax.
      std::vector<Eigen::Vector3d> centres;
      for (size_t k = 0; k < p.observations.size(); ++k) {
        if (!out[k]) centres.push_back(CentreOf(PoseOf(p.observations[k].image)));
      }
      if (MaxAngle(centres, X) < o.min_angle_deg * kDegToRad) kept = 0;
    }
    if (kept == static_cast<int>(p.observations.size())) continue;
    if (kept < 2) std::fill(out.begin(), out.end(), 1);  // one ray fixes no point.
    removed += RemoveObservations(static_cast<int>(i), out);
  }
  return removed;
}

int Scene::RemoveObservations(int point, const std::vector<char>& out) {
  Point& p = points[point];
  std::vector<FeatureRef> observations_left;
  std::vector<int> entries_left;
  int removed = 0;
  for (size_t k = 0; k < p.observations.size(); ++k) {
    if (!out[k]) {
      observations_left.push_back(p.observations[k]);
      entries_left.push_back(p.entries[k]);
      continue;
    }
    Observation& ob = observations[p.entries[k]];
    const Status s = solver.RemoveFactor(ob.factor);
    RISE_CHECK(s.ok()) << s.message();  // each observation's factor is removed once, here.
    ob.removed = true;
    views[ob.image].point_of[ob.keypoint] = -1;
    ++removed;
  }
  p.observations = std::move(observations_left);
  p.entries = std::move(entries_left);
  removed_observations += removed;
  return removed;
}

bool Scene::IsTwoViewPoint(int point) const {
  const Point& p = points[point];
  std::vector<int> images;
  for (const FeatureRef& f : p.observations) {
    images.push_back(f.image);
    const auto it = track_of.find(Key(f.image, f.feature));
    if (it == track_of.end()) continue;  // a guided observation: not on a track.
    for (const FeatureRef& g : tracks.tracks[it->second].features) images.push_back(g.image);
  }
  std::sort(images.begin(), images.end());
  return p.observations.size() >= 2 && std::unique(images.begin(), images.end()) - images.begin() == 2;
}

int Scene::RemoveTwoViewPoints() {
  int removed = 0;
  for (size_t i = 0; i < points.size(); ++i) {
    if (!IsTwoViewPoint(static_cast<int>(i))) continue;
    RemoveObservations(static_cast<int>(i), std::vector<char>(points[i].observations.size(), 1));
    ++removed;
  }
  return removed;
}

int Scene::num_points() const {
  int n = 0;
  for (const Point& p : points) n += p.observations.size() >= 2 ? 1 : 0;
  return n;
}

void Scene::ObservePoints(int view, const std::vector<std::pair<int, int>>& corr) {
  for (const auto& [k, point] : corr) {
    if (Sees(point, view) || views[view].point_of[k] >= 0) continue;
    const double e = ErrorIn(view, PointOf(point), k);
    if (e >= 0.0 && e <= AdmitErrorPx()) AddObservation(point, view, k);
  }
}

int Scene::ContinueTracks(int view) {
  const View& v = views[view];
  if (!o.guided_matching || !v.index || v.index->empty() || v.features.descriptors.empty()) return 0;
  const double* pose = PoseOf(view);
  const PinholeIntrinsics K = IntrinsicsOf(view);
  const double radius = AdmitErrorPx();
  // Points the view does not observe that project into its image, with the
  // descriptor of their last observation as the query.
  std::vector<int> candidates;
  std::vector<Eigen::Vector2d> projected;
  for (size_t i = 0; i < points.size(); ++i) {
    const Point& p = points[i];
    if (p.observations.size() < 2 || Sees(static_cast<int>(i), view)) continue;
    const FeatureRef& last = p.observations.back();
    const DescriptorMatrix& Dl = views[last.image].features.descriptors;
    if (Dl.type() != v.features.descriptors.type() || Dl.cols() != v.features.descriptors.cols()) continue;
    const Eigen::Vector3d X = PointOf(static_cast<int>(i));
    double px[2];
    if (!ProjectPinholeRadTan(pose, K.data(), X.data(), px, nullptr, nullptr, nullptr)) continue;
    if (!(px[0] >= -radius && px[1] >= -radius && px[0] < v.features.width + radius &&
          px[1] < v.features.height + radius)) {
      continue;
    }
    candidates.push_back(static_cast<int>(i));
    projected.emplace_back(px[0], px[1]);
  }
  if (candidates.empty()) return 0;
  DescriptorMatrix queries(static_cast<int>(candidates.size()), v.features.descriptors.cols(),
                           v.features.descriptors.type());
  for (size_t c = 0; c < candidates.size(); ++c) {
    const FeatureRef& last = points[candidates[c]].observations.back();
    queries.CopyRow(static_cast<int>(c), views[last.image].features.descriptors, last.feature);
  }
  // The view's nearest neighbour of the query must be distinct (Lowe's
  // ratio against the second) and lie where the pose puts the point. A
  // bound on the distance within the radius alone admitted enough wrong
  // matches to cost KITTI a fifth of its accuracy (docs/benchmarks.md).
  std::vector<std::vector<DescriptorMatch>> knn;
  v.index->Knn(queries, 2, &knn);
  std::vector<std::pair<float, int>> best_for(v.features.keypoints.size(), {std::numeric_limits<float>::max(), -1});
  for (size_t c = 0; c < knn.size() && c < candidates.size(); ++c) {
    if (knn[c].size() < 2 || !(knn[c][0].distance < 0.8f * knn[c][1].distance)) continue;
    const int k = knn[c][0].train;
    if (k < 0 || k >= static_cast<int>(v.features.keypoints.size()) || v.point_of[k] >= 0) continue;
    if ((v.features.keypoints[k] - projected[c]).norm() > radius) continue;
    if (knn[c][0].distance < best_for[k].first) best_for[k] = {knn[c][0].distance, candidates[c]};  // one point per keypoint.
  }
  int added = 0;
  for (size_t k = 0; k < best_for.size(); ++k) {
    const int point = best_for[k].second;
    if (point < 0 || Sees(point, view)) continue;
    AddObservation(point, view, static_cast<int>(k));
    ++added;
  }
  guided_observations += added;
  return added;
}

std::vector<FeatureRef> Scene::Completions(int point, const Track& track, int new_view) const {
  const Eigen::Vector3d X = PointOf(point);
  std::vector<FeatureRef> out;
  for (const FeatureRef& f : track.features) {
    if (!views[f.image].registered || views[f.image].point_of[f.feature] >= 0 || Sees(point, f.image)) continue;
    // One keypoint per image: a split component may hold two of one image.
    if (std::any_of(out.begin(), out.end(), [&](const FeatureRef& g) { return g.image == f.image; })) continue;
    const double e = ErrorIn(f.image, X, f.feature);
    const double admit = f.image == new_view ? AdmitErrorPx() : o.max_error_px;
    if (e >= 0.0 && e <= admit) out.push_back(f);
  }
  return out;
}

int Scene::PointOfTrack(const Track& track, bool* conflict) const {
  int point = -1;
  *conflict = false;
  for (const FeatureRef& f : track.features) {
    const int p = views[f.image].point_of[f.feature];
    if (p >= 0 && point >= 0 && p != point) *conflict = true;
    if (p >= 0) point = p;
  }
  return point;
}

void Scene::CompleteFrom(int point, const Track& component) {
  for (const FeatureRef& f : Completions(point, component, /*new_view=*/-1)) AddObservation(point, f.image, f.feature);
}

bool Scene::MergePoints(int keep, int gone) {
  Point& a = points[keep];
  Point& b = points[gone];
  if (keep == gone || a.observations.empty() || b.observations.empty()) return false;
  const Eigen::Vector3d X = PointOf(keep);
  for (const FeatureRef& f : b.observations) {
    if (Sees(keep, f.image)) return false;  // two keypoints of one image would be one point.
    const double e = ErrorIn(f.image, X, f.feature);
    if (!(e >= 0.0 && e <= o.max_error_px)) return false;
  }
  const std::vector<FeatureRef> moved = b.observations;
  for (int entry : b.entries) {
    Observation& ob = observations[entry];
    const Status s = solver.RemoveFactor(ob.factor);
    RISE_CHECK(s.ok()) << s.message();  // a live observation's factor, removed once.
    ob.removed = true;
    views[ob.image].point_of[ob.keypoint] = -1;
    ++removed_observations;
  }
  b.observations.clear();
  b.entries.clear();
  for (const FeatureRef& f : moved) AddObservation(keep, f.image, f.feature);
  ++merged_points;
  return true;
}

int Scene::ExtendTracks(int new_view, bool create_points) {
  const size_t before = observations.size();
  for (size_t t = 0; t < tracks.tracks.size(); ++t) {
    const Track& track = tracks.tracks[t];
    const int split = tracks.component[t];
    bool conflict = false;
    int point = PointOfTrack(track, &conflict);
    if (conflict) {
      // Two points on one track (a loop closed, or a track that broke and
      // met itself again): the one seen more often takes the other's
      // observations where they all reproject at its position (COLMAP's
      // MergeTracks); otherwise the track stays as it is.
      std::vector<int> distinct;
      for (const FeatureRef& f : track.features) {
        const int p = views[f.image].point_of[f.feature];
        if (p >= 0 && std::find(distinct.begin(), distinct.end(), p) == distinct.end()) distinct.push_back(p);
      }
      std::stable_sort(distinct.begin(), distinct.end(), [&](int x, int y) {
        return points[x].observations.size() > points[y].observations.size();
      });
      bool merged_all = true;
      for (size_t k = 1; k < distinct.size(); ++k) merged_all = MergePoints(distinct[0], distinct[k]) && merged_all;
      if (!merged_all) continue;
      point = distinct[0];
    }
    if (point >= 0) {
      for (const FeatureRef& f : Completions(point, track, new_view)) AddObservation(point, f.image, f.feature);
      if (split >= 0) CompleteFrom(point, tracks.split_components[split]);
      continue;
    }
    if (!create_points) continue;
    std::vector<FeatureRef> obs;
    std::vector<const double*> poses;
    std::vector<Eigen::Vector2d> rays;
    for (const FeatureRef& f : track.features) {
      if (!views[f.image].registered) continue;
      obs.push_back(f);
      poses.push_back(PoseOf(f.image));
      rays.push_back(RaysOf(f.image)[f.feature]);
    }
    if (obs.size() < 2) continue;
    Eigen::Vector3d X;
    if (!TriangulateLinear(poses, rays, &X)) continue;
    std::vector<FeatureRef> good;
    std::vector<Eigen::Vector3d> centres;
    for (const FeatureRef& f : obs) {
      const double e = ErrorIn(f.image, X, f.feature);
      if (e >= 0.0 && e <= o.max_error_px) good.push_back(f), centres.push_back(CentreOf(PoseOf(f.image)));
    }
    if (good.size() < 2 || MaxAngle(centres, X) < o.min_angle_deg * kDegToRad) continue;
    Point p;
    p.var = solver.AddVariable(Manifold::kEuclidean, VariableRole::kPoint, X.data(), 3);
    p.rgb = views[good[0].image].features.colors[good[0].feature];
    points.push_back(p);
    for (const FeatureRef& f : good) AddObservation(static_cast<int>(points.size()) - 1, f.image, f.feature);
    if (split >= 0) CompleteFrom(static_cast<int>(points.size()) - 1, tracks.split_components[split]);
  }
  // Merges add their moved observations again; the count is what changed.
  return static_cast<int>(observations.size() - before);
}

double Scene::RmsError() const {
  double ss = 0.0;
  int n = 0;
  for (const Observation& f : observations) {
    if (f.removed) continue;
    const double e = ErrorIn(f.image, PointOf(f.point), f.keypoint);
    if (e >= 0.0) ss += e * e, ++n;
  }
  return n > 0 ? std::sqrt(ss / n) : 0.0;
}

int Scene::num_registered() const {
  int n = 0;
  for (const View& v : views) n += v.registered ? 1 : 0;
  return n;
}

}  // namespace rise::internal
