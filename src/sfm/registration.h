// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_SRC_SFM_REGISTRATION_H_
#define RISE_SRC_SFM_REGISTRATION_H_

// How views join the reconstruction: the first pair by its essential matrix,
// then each view by PnP RANSAC against its tracks' points (fewer inliers do
// when an essential matrix confirms the rotation), or, seeing too few points
// for that, by the relative pose of an essential matrix with a registered
// view. Each strategy returns a typed result; the English that SfmViewReport
// carries (and rise sfm prints and reports) is made from it here only.
#include <string>
#include <vector>

#include "rise/sfm/incremental_sfm.h"

#include "scene.h"
#include "two_view.h"

namespace rise::internal {

// Points that must agree on a relative registration's baseline to set it.
constexpr int kMinScaleSupport = 3;
// How close an essential matrix's rotation must be to confirm a PnP pose
// with fewer than SfmOptions::pnp_min_inliers inliers.
constexpr double kMaxConfirmedRotationErrorDeg = 2.0;

enum class RegistrationFailure {
  kNone,                   // registered.
  kTooFewCorrespondences,  // PnP: fewer 2D-3D correspondences than the fewest inliers that could register.
  kTooFewInliers,          // PnP: fewer inliers than pnp_min_inliers, and no essential matrix confirms the rotation.
  kRelativeDisabled,       // SfmOptions::relative_registration is off.
  kNoPartner,              // no registered view shares an essential matrix with init_min_inliers inliers.
  kEssentialDoesNotHold,   // a partner's essential matrix, verified again under the current intrinsics, fails.
  kTooLittleParallax,      // a partner's essential matrix has too little parallax (or too few points in front).
  kNoBaseline,             // too few near points fix the baseline, and the partner has no registered neighbour.
};

// The first pair: the verified pair with most inliers whose two-view
// triangulation has enough parallax and enough points in front.
struct InitialPair {
  bool found = false;
  int a = -1, b = -1;  // a < b.
};

// What RegisterByPnp did, with the counts its message names.
struct PnpRegistration {
  // kNone, kTooFewCorrespondences or kTooFewInliers.
  RegistrationFailure failure = RegistrationFailure::kNone;
  int correspondences = 0;  // 2D-3D: the view's keypoints whose tracks have a point.
  int inliers = 0;          // of a finite PnP pose (0 when PnP failed or did not run).
  // The thresholds met or missed: pnp_min_inliers, pnp_min_confirmed_inliers.
  int min_inliers = 0, min_confirmed_inliers = 0;
  int confirmed_by = -1;  // registered with < min_inliers: the view whose essential matrix gave the rotation.
  bool registered() const { return failure == RegistrationFailure::kNone; }
};

// How a relative registration's baseline got its length.
enum class BaselineSource {
  kNearPoints,       // the scale that most seen points fit, and not at half or twice it.
  kPartnerBaseline,  // the partner's distance to its nearest registered view.
};

// One partner a relative registration tried and gave up on.
struct PartnerFailure {
  RegistrationFailure failure = RegistrationFailure::kNone;  // kEssentialDoesNotHold, kTooLittleParallax, kNoBaseline.
  int partner = -1;
  double parallax_rad = 0.0;  // kTooLittleParallax: the median.
};

// What RegisterRelative did: how it registered, or every reason it did not.
struct RelativeRegistration {
  // kNone (registered), kRelativeDisabled, kNoPartner, or the last partner's
  // failure (every partner's is in `tried`).
  RegistrationFailure failure = RegistrationFailure::kNone;
  int min_shared_inliers = 0;         // kNoPartner: init_min_inliers.
  std::vector<PartnerFailure> tried;  // in the order tried (most inliers first).
  // Registered: the partner, and where the baseline's length came from.
  int partner = -1;
  BaselineSource baseline = BaselineSource::kNearPoints;
  int support = 0;  // points that pin the chosen scale (kNearPoints: >= kMinScaleSupport).
  bool registered() const { return failure == RegistrationFailure::kNone; }
};

// Registers the first pair (its first view the gauge, a factor holding the
// unit baseline) and triangulates its tracks; nothing changes when no pair
// qualifies.
InitialPair InitializeFromBestPair(const std::vector<ViewPair>& pairs, const SfmOptions& options, Scene* scene);

// PnP RANSAC against the points that this view's tracks already have; on
// success the view observes the inlier points and its tracks are extended.
PnpRegistration RegisterByPnp(int view, const std::vector<ViewPair>& pairs, const SfmOptions& options, Scene* scene);

// A view that sees too few points for PnP (a turn, new ground) but shares a
// well-verified essential matrix, with enough parallax, with a registered
// view takes that relative pose. Its baseline's length comes from the
// points it does see where they agree on one (a 1-D consensus), else from
// the partner's distance to its nearest registered view, as in a steadily
// moving sequence; RISE then refines it with the rest. Partners are tried
// by most inliers.
RelativeRegistration RegisterRelative(int view,
                                      const std::vector<ViewPair>& pairs,
                                      const SfmOptions& options,
                                      Scene* scene);

// The report messages (SfmViewReport::message): how a view registered, or
// why not. `view`: the view whose AddView found (or waits for) the pair. A
// failed relative registration gives its reasons joined by "; " (none when
// disabled, or when no partner had a baseline to lend).
std::string Message(const InitialPair& pair, int view);
std::string Message(const PnpRegistration& pnp);
std::string Message(const RelativeRegistration& relative);
// A view that neither strategy registered: both reasons, for the user.
std::string NotRegisteredMessage(const PnpRegistration& pnp, const RelativeRegistration& relative);

}  // namespace rise::internal

#endif  // RISE_SRC_SFM_REGISTRATION_H_
