// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_SRC_SFM_TWO_VIEW_H_
#define RISE_SRC_SFM_TWO_VIEW_H_

#include <vector>

#include "rise/core/se3.h"
#include "rise/sfm/features.h"
#include "rise/sfm/incremental_sfm.h"

#include "scene.h"

namespace rise::internal {

// Two views whose matches passed geometric verification (a < b, input order).
struct ViewPair {
  int a = 0, b = 0;
  TwoViewGeometry geometry;  // b_from_a when an essential matrix.
};

// The other view of a pair that has `view`.
inline int PartnerOf(const ViewPair& pair, int view) { return pair.a == view ? pair.b : pair.a; }

// Matches `view` against up to options.window earlier usable views, and
// against the older views loop detection finds (loop_detection.h), verifies
// each under the current intrinsics, and keeps the verified pairs (in
// *pairs, their inliers in scene->builder; call scene->RebuildTracks()
// after). Returns the number of verified inliers; the older views verified
// go to *loop_views.
int MatchAgainstWindow(
    int view, const SfmOptions& options, Scene* scene, std::vector<ViewPair>* pairs, std::vector<int>* loop_views);

// The pair's matches verified again under the current intrinsics, which RISE
// may have refined since the pair was verified.
TwoViewGeometry VerifyAgain(const ViewPair& pair, const VerifyOptions& options, const Scene& scene);

// The pairs of `view` whose other view is registered and whose essential
// matrix has at least min_inliers inliers, in the order of `pairs`.
std::vector<const ViewPair*> EssentialPairsWithRegistered(const std::vector<ViewPair>& pairs,
                                                          const Scene& scene,
                                                          int view,
                                                          int min_inliers);

// Median triangulation angle (radians) of two views' verified matches under
// the given poses, over the matches that triangulate in front of both
// (counted in *in_front); 0 with none.
double MedianParallax(
    int a, int b, const Vector6d& pa, const Vector6d& pb, const FeatureMatches& inliers, Scene* scene, int* in_front);

}  // namespace rise::internal

#endif  // RISE_SRC_SFM_TWO_VIEW_H_
