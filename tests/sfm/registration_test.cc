// SPDX-License-Identifier: BSD-3-Clause
// The report messages made from typed registration results, word for word:
// rise sfm prints them and its reports keep them, so they are part of the
// output (every reason, and how the relative reasons chain).
#include "sfm/registration.h"

#include <string>

#include <gtest/gtest.h>

#include "sfm/geometry.h"

namespace rise::internal {
namespace {

PnpRegistration Pnp(RegistrationFailure failure, int correspondences, int inliers) {
  PnpRegistration pnp;
  pnp.failure = failure;
  pnp.correspondences = correspondences;
  pnp.inliers = inliers;
  pnp.min_inliers = 20;
  pnp.min_confirmed_inliers = 10;
  return pnp;
}

TEST(RegistrationMessageTest, InitialPair) {
  EXPECT_EQ(Message(InitialPair(), 3), "waiting for an initial pair (enough inliers and parallax)");
  InitialPair pair;
  pair.found = true;
  pair.a = 0;
  pair.b = 1;
  EXPECT_EQ(Message(pair, 1), "initial pair with view 0");
  // A pair of earlier views found when a later one arrives names both.
  pair.b = 2;
  EXPECT_EQ(Message(pair, 4), "initial pair with view 0 with view 2");
}

TEST(RegistrationMessageTest, Pnp) {
  EXPECT_EQ(Message(Pnp(RegistrationFailure::kNone, 300, 165)), "registered by PnP (165 inliers)");
  PnpRegistration confirmed = Pnp(RegistrationFailure::kNone, 40, 12);
  confirmed.confirmed_by = 4;
  EXPECT_EQ(Message(confirmed),
            "registered by PnP (12 inliers, rotation confirmed by the essential matrix with view 4)");
  EXPECT_EQ(Message(Pnp(RegistrationFailure::kTooFewCorrespondences, 7, 0)), "7 2D-3D correspondences, fewer than 10");
  EXPECT_EQ(Message(Pnp(RegistrationFailure::kTooFewInliers, 40, 9)),
            "40 2D-3D correspondences, 9 PnP inliers (at least 20 needed, or 10 with a rotation that an essential "
            "matrix confirms)");
}

TEST(RegistrationMessageTest, Relative) {
  RelativeRegistration relative;
  relative.partner = 3;
  relative.support = 892;
  EXPECT_EQ(Message(relative), "registered by its essential matrix with view 3, scale from 892 near points");
  relative.baseline = BaselineSource::kPartnerBaseline;
  relative.support = 1;
  EXPECT_EQ(Message(relative), "registered by its essential matrix with view 3, scale from view 3's baseline");
}

TEST(RegistrationMessageTest, NotRegisteredChainsEveryReason) {
  const PnpRegistration pnp = Pnp(RegistrationFailure::kTooFewCorrespondences, 7, 0);
  RelativeRegistration disabled;
  disabled.failure = RegistrationFailure::kRelativeDisabled;
  EXPECT_EQ(NotRegisteredMessage(pnp, disabled),
            "not registered (7 2D-3D correspondences, fewer than 10); retried after later views");

  RelativeRegistration no_partner;
  no_partner.failure = RegistrationFailure::kNoPartner;
  no_partner.min_shared_inliers = 50;
  EXPECT_EQ(NotRegisteredMessage(pnp, no_partner),
            "not registered (7 2D-3D correspondences, fewer than 10; no registered view shares 50 verified "
            "matches); retried after later views");

  // Each partner tried says why, in order; one without a baseline to borrow says nothing.
  RelativeRegistration tried;
  tried.tried = {{RegistrationFailure::kEssentialDoesNotHold, 2},
                 {RegistrationFailure::kNoBaseline, 0},
                 {RegistrationFailure::kTooLittleParallax, 1, 0.5 * kDegToRad}};
  tried.failure = tried.tried.back().failure;
  EXPECT_EQ(NotRegisteredMessage(Pnp(RegistrationFailure::kTooFewInliers, 40, 9), tried),
            "not registered (40 2D-3D correspondences, 9 PnP inliers (at least 20 needed, or 10 with a rotation "
            "that an essential matrix confirms); its essential matrix with view 2 does not hold; too little "
            "parallax with view 1 (median 0.500000 degrees)); retried after later views");

  RelativeRegistration only_no_baseline;
  only_no_baseline.tried = {{RegistrationFailure::kNoBaseline, 0}};
  only_no_baseline.failure = RegistrationFailure::kNoBaseline;
  EXPECT_EQ(NotRegisteredMessage(pnp, only_no_baseline),
            "not registered (7 2D-3D correspondences, fewer than 10); retried after later views");
}

}  // namespace
}  // namespace rise::internal
