// SPDX-License-Identifier: BSD-3-Clause
// Which older views a new view looks like, so that a sequence that returns
// to a place is matched against the views that saw it first, beyond the
// sequential matching window (COLMAP's sequential matcher does this with a
// vocabulary tree). A sample of the new view's descriptors is looked up in
// each older view's FLANN index, which every view keeps anyway: the share
// that passes Lowe's ratio test is how much of the older view it sees. A
// vocabulary trained online from the first view did not separate places:
// with far fewer words than descriptors, every view fills every word.
#ifndef RISE_SRC_SFM_LOOP_DETECTION_H_
#define RISE_SRC_SFM_LOOP_DETECTION_H_

#include <vector>

#include "rise/sfm/features.h"

#include "scene.h"

namespace rise::internal {

// At most `size` rows of `descriptors`, evenly spaced (all when fewer).
DescriptorMatrix SampleRows(const DescriptorMatrix& descriptors, int size);

// The share of `sample`'s rows whose nearest neighbour in `index` passes
// Lowe's ratio test against the second nearest; 0 when either is empty or
// their descriptor kinds differ.
double SharedFraction(const DescriptorMatrix& sample, const FeatureIndex& index, double ratio);

struct LoopCandidate {
  int view = -1;
  double shared = 0.0;  // SharedFraction of the new view's sample in it.
};

// Up to options.loop_candidates registered views before `first_in_window`
// (the oldest view the window matched; at most 32 of them scored, evenly
// spaced) that share at least options.loop_min_shared of a sample of
// `view`'s descriptors, most shared first (ties: the older view).
std::vector<LoopCandidate> FindLoopCandidates(int view, int first_in_window, const SfmOptions& options,
                                              const Scene& scene);

}  // namespace rise::internal

#endif  // RISE_SRC_SFM_LOOP_DETECTION_H_
