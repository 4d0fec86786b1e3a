// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_SRC_SFM_INCREMENTAL_SFM_INSPECTOR_H_
#define RISE_SRC_SFM_INCREMENTAL_SFM_INSPECTOR_H_

#include <functional>

#include "rise/sfm/features.h"
#include "rise/sfm/incremental_sfm.h"

#include "registration.h"

namespace rise::internal {

// Read access to an IncrementalSfm's typed registration results, so that
// tests check the reason a view did or did not register rather than match
// the report's English.
class SfmInspector {
 public:
  explicit SfmInspector(const IncrementalSfm& sfm) : sfm_(sfm) {}

  // The latest attempt to register the view by PnP, or by a relative pose
  // (in AddView or a retry after a later view); nullptr if none was made.
  // A registered view's is the one that registered it. Valid until the next
  // AddView.
  const PnpRegistration* last_pnp(int view) const;
  const RelativeRegistration* last_relative(int view) const;
  // Points in the solver whose observations and tracks span two images only.
  int two_view_points() const;
  // Free keypoints of registered views on a point's track (or on the split
  // component it came from) that reproject within max_error_px of the point:
  // what track completion would add now.
  int completable_observations() const;

 private:
  const IncrementalSfm& sfm_;
};

// Write access for robustness tests: a filter that every view pair's
// putative matches (window and loop pairs alike) pass through before
// geometric verification, e.g. to replace some with wrong ones.
class SfmTestHooks {
 public:
  explicit SfmTestHooks(IncrementalSfm* sfm) : sfm_(*sfm) {}
  // filter(a, b, matches): a < b are the views; may change the matches.
  void SetMatchFilter(std::function<void(int, int, FeatureMatches*)> filter);

 private:
  IncrementalSfm& sfm_;
};

}  // namespace rise::internal

#endif  // RISE_SRC_SFM_INCREMENTAL_SFM_INSPECTOR_H_
