// SPDX-License-Identifier: BSD-3-Clause
#include "two_view.h"

#include <algorithm>
#include <utility>

#include "rise/core/triangulation.h"

#include "geometry.h"
#include "loop_detection.h"

namespace rise::internal {

int MatchAgainstWindow(
    int view, const SfmOptions& options, Scene* scene, std::vector<ViewPair>* pairs, std::vector<int>* loop_views) {
  std::vector<View>& views = scene->views;
  int inliers = 0;
  auto match = [&](int prev) {
    FeatureMatches m = MatchFeatures(
        views[prev].features, *views[prev].index, views[view].features, *views[view].index, options.matching);
    if (scene->match_filter) scene->match_filter(prev, view, &m);
    CameraCalibration ka = scene->CalibrationOf(prev), kb = scene->CalibrationOf(view);
    TwoViewGeometry g = VerifyMatches(views[prev].features, views[view].features, m, &ka, &kb, options.verify);
    if (g.model == TwoViewGeometry::Model::kNone) return false;
    inliers += static_cast<int>(g.inliers.size());
    scene->builder.AddMatches(prev, view, g.inliers);
    pairs->push_back({prev, view, std::move(g)});
    return true;
  };
  int matched = 0;
  int first_in_window = view;
  for (int prev = view - 1; prev >= 0 && matched < options.window; --prev) {
    if (!views[prev].usable) continue;
    ++matched;
    first_in_window = prev;
    match(prev);
  }
  for (const LoopCandidate& c : FindLoopCandidates(view, first_in_window, options, *scene)) {
    if (match(c.view)) loop_views->push_back(c.view);
  }
  return inliers;
}

TwoViewGeometry VerifyAgain(const ViewPair& pair, const VerifyOptions& options, const Scene& scene) {
  CameraCalibration ka = scene.CalibrationOf(pair.a), kb = scene.CalibrationOf(pair.b);
  return VerifyMatches(
      scene.views[pair.a].features, scene.views[pair.b].features, pair.geometry.inliers, &ka, &kb, options);
}

std::vector<const ViewPair*> EssentialPairsWithRegistered(const std::vector<ViewPair>& pairs,
                                                          const Scene& scene,
                                                          int view,
                                                          int min_inliers) {
  std::vector<const ViewPair*> out;
  for (const ViewPair& p : pairs) {
    if (p.a != view && p.b != view) continue;
    if (scene.views[PartnerOf(p, view)].registered && p.geometry.model == TwoViewGeometry::Model::kEssential &&
        static_cast<int>(p.geometry.inliers.size()) >= min_inliers) {
      out.push_back(&p);
    }
  }
  return out;
}

double MedianParallax(
    int a, int b, const Vector6d& pa, const Vector6d& pb, const FeatureMatches& inliers, Scene* scene, int* in_front) {
  std::vector<double> angles;
  const Eigen::Vector3d ca = CentreOf(pa.data()), cb = CentreOf(pb.data());
  for (const auto& [i, j] : inliers) {
    Eigen::Vector3d X;
    if (!TriangulateLinear({pa.data(), pb.data()}, {scene->RaysOf(a)[i], scene->RaysOf(b)[j]}, &X)) continue;
    const Eigen::Vector3d Xa = RotationOf(pa.data()) * X + pa.tail<3>();
    const Eigen::Vector3d Xb = RotationOf(pb.data()) * X + pb.tail<3>();
    if (Xa.z() <= 0.0 || Xb.z() <= 0.0) continue;
    angles.push_back(MaxAngle({ca, cb}, X));
  }
  *in_front = static_cast<int>(angles.size());
  if (angles.empty()) return 0.0;
  std::nth_element(angles.begin(), angles.begin() + angles.size() / 2, angles.end());
  return angles[angles.size() / 2];
}

}  // namespace rise::internal
