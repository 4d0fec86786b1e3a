// SPDX-License-Identifier: BSD-3-Clause
// IncrementalSfm on a rendered sequence with known poses: every view
// registers, online, and after a similarity alignment the cameras agree with
// the ground truth; bad views are reported, never fatal; the exports are
// consistent with the reconstruction. How each view registered (or why
// not) is checked on the typed results, through SfmInspector.
#include "rise/sfm/incremental_sfm.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <gtest/gtest.h>
#include <opencv2/core.hpp>

#include "rise/core/so3.h"
#include "rise/model/problem.h"
#include "rise/sfm/export.h"
#include "rise/sfm/synthetic_sequence.h"

#include "sfm/batch_polish.h"
#include "sfm/incremental_sfm_inspector.h"
#include "sfm/registration.h"
#include "testing/rendered_sequence.h"

namespace rise {
namespace {

Eigen::Matrix3d Rotation(const Vector6d& pose) { return AngleAxisToRotationMatrix(pose.head<3>()); }
Eigen::Vector3d Centre(const Vector6d& pose) { return -Rotation(pose).transpose() * pose.tail<3>(); }

// The registration-path tests run on the first views only (the sanitizer
// pass pays for every view).
constexpr int kShortRun = 5;
// The clean run's bounds on the rendered ring, which the perturbed runs must
// keep too: under 0.5 degrees, and under 1% of the scene (cameras 4 m from the box).
constexpr double kMaxRotationDeg = 0.5;
constexpr double kMaxCentreM = 0.01 * 4.0;

class IncrementalSfmTest : public testing::RenderedSequenceTest {
 protected:
  // Adds the first kShortRun views: every one after the first pair (views 0
  // and 1) registers as it arrives. Returns their reports.
  static std::vector<SfmViewReport> AddShortRun(IncrementalSfm* sfm) {
    std::vector<SfmViewReport> reports;
    for (int i = 0; i < kShortRun; ++i) {
      reports.push_back(sfm->AddView(sequence_->names[i], View(i)));
      const SfmViewReport& r = reports.back();
      if (i >= 2) {
        EXPECT_TRUE(r.registered) << r.name << ": " << r.message;
      }
    }
    EXPECT_EQ(sfm->num_registered(), kShortRun);
    return reports;
  }

  static void SetUpTestSuite() {
    SyntheticSequenceOptions o;
    o.num_views = 8;
    o.arc_deg = 42.0;  // 6 degrees between consecutive views.
    RenderSequence(o);
  }
  static CameraCalibration Calibration() {
    CameraCalibration c;
    c.intrinsics = sequence_->intrinsics;
    c.image_width = sequence_->width;
    c.image_height = sequence_->height;
    return c;
  }

  // A calibrated run of one side of a comparison. OpenCV's RANSAC draws from
  // a per-thread RNG that earlier runs in this process leave anywhere; seeded,
  // both sides draw the same samples, so their difference is the option's.
  static std::unique_ptr<IncrementalSfm> SeededRun(const SfmOptions& o) {
    cv::setRNGSeed(12345);
    auto sfm = std::make_unique<IncrementalSfm>(o);
    sfm->SetCalibration(Calibration());
    return sfm;
  }

  // Max rotation error (degrees) and camera-centre error (m) of the
  // registered views after the similarity that best maps the estimated
  // centres onto the true ones.
  static void Compare(const SfmReconstruction& rec, double* rotation_deg, double* centre_m) {
    std::vector<int> ids;
    for (size_t i = 0; i < rec.views.size(); ++i) {
      if (rec.views[i].registered) ids.push_back(static_cast<int>(i));
    }
    Eigen::Matrix3Xd est(3, ids.size()), truth(3, ids.size());
    for (size_t k = 0; k < ids.size(); ++k) {
      est.col(k) = Centre(rec.views[ids[k]].cam_from_world);
      truth.col(k) = Centre(sequence_->cam_from_world[ids[k]]);
    }
    const Eigen::Matrix4d T = Eigen::umeyama(est, truth, true);
    const double s = T.topLeftCorner<3, 3>().col(0).norm();
    const Eigen::Matrix3d Rs = T.topLeftCorner<3, 3>() / s;
    *rotation_deg = 0.0;
    *centre_m = 0.0;
    for (size_t k = 0; k < ids.size(); ++k) {
      const Eigen::Vector3d c = (T * est.col(k).homogeneous()).head<3>();
      *centre_m = std::max(*centre_m, (c - truth.col(k)).norm());
      // cam_from_world rotation in the aligned world: R_est Rs^T.
      const Eigen::Matrix3d dR = Rotation(sequence_->cam_from_world[ids[k]]).transpose() *
                                 Rotation(rec.views[ids[k]].cam_from_world) * Rs.transpose();
      *rotation_deg = std::max(*rotation_deg, RotationMatrixToAngleAxis(dR).norm() * 180.0 / M_PI);
    }
  }
};

// Fewer features and a shorter window than the defaults keep the tests fast.
SfmOptions TestOptions() {
  SfmOptions o;
  o.features.max_features = 2000;
  o.window = 3;
  return o;
}

TEST(IncrementalSfmOptionsTest, InvalidOptionsAreReportedInsteadOfAborting) {
  SfmOptions o;
  EXPECT_TRUE(o.Validate().ok());
  o.window = 0;
  IncrementalSfm sfm(o);
  EXPECT_NE(sfm.status().message().find("window"), std::string::npos) << sfm.status().message();
  const SfmViewReport r = sfm.AddView("a.png", Image(64, 64, 1, 128));
  EXPECT_TRUE(r.skipped);
  EXPECT_NE(r.message.find("window"), std::string::npos) << r.message;
  const Summary s = sfm.Finish();
  EXPECT_EQ(s.termination, TerminationType::kFailure);
  EXPECT_NE(s.message.find("window"), std::string::npos) << s.message;
  o = SfmOptions();
  o.incremental.regularization = 2.0;
  EXPECT_NE(IncrementalSfm(o).status().message().find("regularization"), std::string::npos);
  o = SfmOptions();
  o.final_round_iterations = 0;
  EXPECT_NE(o.Validate().message().find("final_round_iterations"), std::string::npos);
  o = SfmOptions();
  o.loop_min_shared = 0.0;
  EXPECT_NE(o.Validate().message().find("loop_min_shared"), std::string::npos);
  o = SfmOptions();
  o.loop_candidates = -1;
  EXPECT_NE(o.Validate().message().find("loop_candidates"), std::string::npos);
  o = SfmOptions();
  o.min_angle_deg = std::numeric_limits<double>::quiet_NaN();
  EXPECT_NE(o.Validate().message().find("min_angle_deg"), std::string::npos);
  o = SfmOptions();
  o.init_min_angle_deg = -1.0;
  EXPECT_NE(o.Validate().message().find("init_min_angle_deg"), std::string::npos);
  o = SfmOptions();
  o.admit_max_error_px = std::numeric_limits<double>::infinity();
  EXPECT_NE(o.Validate().message().find("admit_max_error_px"), std::string::npos);
}

TEST_F(IncrementalSfmTest, RegistersEveryViewOnlineAndMatchesTheGroundTruth) {
  IncrementalSfm sfm(TestOptions());
  sfm.SetCalibration(Calibration());
  const int n = static_cast<int>(sequence_->images.size());
  int updates = 0;
  for (int i = 0; i < n; ++i) {
    const SfmViewReport r = sfm.AddView(sequence_->names[i], View(i));
    if (std::getenv("RISE_TEST_VERBOSE") != nullptr) {
      std::printf("view %d: %d features, %d matches, %d points, rms %.3f px; features %.2f s, matching %.2f s, "
                  "registration %.2f s, update %.2f s\n",
                  i, r.features, r.matches, r.points, r.rms_px, r.time_features_s, r.time_matching_s,
                  r.time_registration_s, r.time_update_s);
    }
    ASSERT_FALSE(r.skipped) << r.message;
    EXPECT_GT(r.features, 300) << r.name;
    if (i >= 2) {
      const internal::PnpRegistration* pnp = internal::SfmInspector(sfm).last_pnp(i);
      ASSERT_NE(pnp, nullptr) << r.name;
      EXPECT_EQ(pnp->failure, internal::RegistrationFailure::kNone) << r.name;
      EXPECT_GE(pnp->inliers, sfm.options().pnp_min_inliers) << r.name;
      EXPECT_EQ(pnp->confirmed_by, -1) << r.name;
    }
    if (i >= 1) {
      // Online: the estimate is updated with every view from the first pair on.
      EXPECT_TRUE(r.registered) << r.name << ": " << r.message;
      EXPECT_GT(r.update.update, 0) << r.name;
      EXPECT_FALSE(r.update.failed) << r.update.message;
      EXPECT_LT(r.rms_px, 1.0) << r.name;
      ++updates;
    }
  }
  EXPECT_EQ(sfm.num_registered(), n);
  EXPECT_EQ(updates, n - 1);
  const Summary summary = sfm.Finish();
  EXPECT_TRUE(summary.IsSolutionUsable()) << summary.message;
  const SfmReconstruction rec = sfm.Reconstruction();
  EXPECT_GT(rec.points.size(), 500u);
  double rotation_deg = 0.0, centre_m = 0.0;
  Compare(rec, &rotation_deg, &centre_m);
  RecordProperty("rotation_error_deg", std::to_string(rotation_deg));
  RecordProperty("centre_error_m", std::to_string(centre_m));
  EXPECT_LT(rotation_deg, kMaxRotationDeg);
  EXPECT_LT(centre_m, kMaxCentreM);
  // The gauge: the first pair (views 0 and 1, 6 degrees apart) keeps view 0
  // at the origin and a unit baseline.
  EXPECT_EQ(rec.views[0].cam_from_world, Vector6d::Zero());
  EXPECT_NEAR((Centre(rec.views[1].cam_from_world) - Centre(rec.views[0].cam_from_world)).norm(), 1.0, 1e-3);
  // Points reproject as the report says.
  std::vector<double> errors;
  for (const SfmReconstruction::Point& p : rec.points) {
    EXPECT_GE(p.observations.size(), 2u);
    for (const SfmReconstruction::Observation& ob : p.observations) errors.push_back(ob.error_px);
  }
  std::sort(errors.begin(), errors.end());
  EXPECT_LT(errors[errors.size() / 2], 0.5);
}


// Robustness: with 10% of every pair's putative matches replaced by wrong
// ones (a random keypoint of the second view), the first views still register
// and the cameras stay within the clean run's bounds; verification and the
// robust kernel keep the wrong matches out of the poses.
TEST_F(IncrementalSfmTest, TenPercentWrongMatchesKeepThePosesWithinTheCleanBounds) {
  IncrementalSfm sfm(TestOptions());
  sfm.SetCalibration(Calibration());
  std::mt19937 rng(11);
  int replaced = 0, total = 0;
  internal::SfmTestHooks(&sfm).SetMatchFilter([&](int, int, FeatureMatches* matches) {
    // Any keypoint of the second view up to the highest one matched.
    int keypoints = 0;
    for (const auto& m : *matches) keypoints = std::max(keypoints, m.second + 1);
    std::uniform_int_distribution<int> any(0, std::max(0, keypoints - 1));
    for (auto& [i, j] : *matches) {
      if (std::uniform_real_distribution<double>(0.0, 1.0)(rng) < 0.1) j = any(rng), ++replaced;
    }
    total += static_cast<int>(matches->size());
  });
  for (int i = 0; i < kShortRun; ++i) {
    const SfmViewReport r = sfm.AddView(sequence_->names[i], View(i));
    EXPECT_TRUE(i == 0 || r.registered) << r.name << ": " << r.message;
  }
  EXPECT_EQ(sfm.num_registered(), kShortRun);
  ASSERT_GT(total, 0);
  EXPECT_NEAR(static_cast<double>(replaced) / total, 0.1, 0.02);
  ASSERT_TRUE(sfm.Finish().IsSolutionUsable());
  const SfmReconstruction rec = sfm.Reconstruction();
  double rotation_deg = 0.0, centre_m = 0.0;
  Compare(rec, &rotation_deg, &centre_m);
  std::printf("10%% wrong matches (%d of %d): rotation %.3f deg, centres %.4f m, %zu points\n", replaced, total,
              rotation_deg, centre_m, rec.points.size());
  // The clean run's bounds (RegistersEveryViewOnlineAndMatchesTheGroundTruth).
  EXPECT_LT(rotation_deg, kMaxRotationDeg);
  EXPECT_LT(centre_m, kMaxCentreM);
}

// Observations that reproject above max_error_px after an update leave the
// solver (IncrementalSolver::RemoveFactor). At 0.3 px (triangulation admits
// only that much, PnP and track extension up to admit_max_error_px, and the
// updates move them) many do (about 1100 here); the counts add up (every
// reprojection factor is in the solver or removed, beside the first pair's
// scale factor) and the map keeps the clean run's bounds. The final rounds
// take out what they move above the threshold and refine again, so once
// they converge the solver holds exactly the model's observations.
TEST_F(IncrementalSfmTest, ObservationsAboveTheThresholdLeaveTheSolver) {
  SfmOptions o = TestOptions();
  o.max_error_px = 0.3;
  ASSERT_TRUE(o.remove_outliers);
  IncrementalSfm sfm(o);
  sfm.SetCalibration(Calibration());
  int removed = 0;
  for (int i = 0; i < kShortRun; ++i) {
    const SfmViewReport r = sfm.AddView(sequence_->names[i], View(i));
    ASSERT_FALSE(r.update.failed) << r.update.message;
    removed += r.observations_removed;
    const Problem& problem = sfm.solver().problem();
    EXPECT_EQ(problem.num_removed_factors(), removed) << r.name;
    if (i >= 1) {
      EXPECT_EQ(r.observations + removed + 1, problem.num_factors()) << r.name;
    }
  }
  ASSERT_EQ(sfm.num_registered(), kShortRun);
  EXPECT_GT(removed, 0) << "no observation left the solver: the test does not cover removal";
  const Summary finished = sfm.Finish();
  ASSERT_EQ(finished.termination, TerminationType::kConverged) << finished.message;
  const SfmReconstruction rec = sfm.Reconstruction();
  double rotation_deg = 0.0, centre_m = 0.0;
  Compare(rec, &rotation_deg, &centre_m);
  std::printf("%d removed, %zu points, rotation %.3f deg, centres %.4f m\n", removed, rec.points.size(),
              rotation_deg, centre_m);
  EXPECT_LT(rotation_deg, kMaxRotationDeg);
  EXPECT_LT(centre_m, kMaxCentreM);
  size_t in_model = 0;
  for (const SfmReconstruction::Point& p : rec.points) {
    EXPECT_GE(p.observations.size(), 2u);
    in_model += p.observations.size();
  }
  const Problem& problem = sfm.solver().problem();
  EXPECT_EQ(static_cast<size_t>(problem.num_factors() - problem.num_removed_factors() - 1), in_model);
}

// Between Finish's rounds, free keypoints on a point's track that now
// reproject within max_error_px join it (COLMAP completes and merges tracks
// after its global BA). Online, a keypoint of an earlier view joins only at
// the poses of its time; with a threshold inside the noise, as in the
// removal test above, many that left come back within it later.
TEST_F(IncrementalSfmTest, FinishCompletesTracksWhereTheyNowReproject) {
  SfmOptions o = TestOptions();
  o.max_error_px = 0.3;
  auto sfm = SeededRun(o);
  AddShortRun(sfm.get());
  const internal::SfmInspector inspect(*sfm);
  const int before = inspect.completable_observations();
  EXPECT_GT(before, 0) << "nothing to complete after the last view: the test does not cover completion";
  const Summary finished = sfm->Finish();
  ASSERT_EQ(finished.termination, TerminationType::kConverged) << finished.message;
  std::printf("%d completable observations after the last view\n", before);
  EXPECT_EQ(inspect.completable_observations(), 0);
}

// Finish ends with the least-squares fit of the observations it keeps
// (COLMAP's global BA has no loss), so a least-squares batch solve from the
// reconstruction has nothing left to gain. From the robust estimate alone
// (final_least_squares off) it has: the test tells the two apart.
TEST_F(IncrementalSfmTest, FinishEndsAtTheLeastSquaresFitOfItsObservations) {
  double gain[2] = {0.0, 0.0};
  for (bool least_squares : {false, true}) {
    SCOPED_TRACE(least_squares ? "least squares" : "robust only");
    SfmOptions o = TestOptions();
    o.final_least_squares = least_squares;
    ASSERT_NE(o.kernel.type, LossType::kNone);
    auto sfm = SeededRun(o);
    AddShortRun(sfm.get());
    const Summary finished = sfm->Finish();
    ASSERT_EQ(finished.termination, TerminationType::kConverged) << finished.message;
    SfmReconstruction rec = sfm->Reconstruction();
    double rotation_deg = 0.0, centre_m = 0.0;
    Compare(rec, &rotation_deg, &centre_m);
    EXPECT_LT(rotation_deg, kMaxRotationDeg);
    EXPECT_LT(centre_m, kMaxCentreM);
    const Summary polish = internal::PolishReconstruction(RobustKernel(), &rec);
    ASSERT_TRUE(polish.IsSolutionUsable()) << polish.message;
    gain[least_squares ? 1 : 0] = (polish.initial_cost - polish.final_cost) / polish.initial_cost;
    std::printf("%s: a least-squares solve from the model lowers its cost by %.3g (relative)\n",
                least_squares ? "least squares" : "robust only", gain[least_squares ? 1 : 0]);
  }
  EXPECT_LT(gain[1], 1e-6);
  EXPECT_GT(gain[0], 100.0 * gain[1]);
  // --final-batch polishes with the loss the rounds ended with.
  SfmOptions o = TestOptions();
  o.final_batch = true;
  auto sfm = SeededRun(o);
  AddShortRun(sfm.get());
  const Summary finished = sfm->Finish();
  ASSERT_EQ(finished.termination, TerminationType::kConverged) << finished.message;
  EXPECT_NE(finished.message.find("batch dog-leg polish"), std::string::npos) << finished.message;
  SfmReconstruction rec = sfm->Reconstruction();
  const Summary polish = internal::PolishReconstruction(RobustKernel(), &rec);
  ASSERT_TRUE(polish.IsSolutionUsable()) << polish.message;
  EXPECT_LT((polish.initial_cost - polish.final_cost) / polish.initial_cost, 1e-6);
}

// Rays that an update brings under min_angle_deg apart take their point out
// of the solver, so after every view each point of the model keeps two rays
// that far apart. With a threshold inside the scene's spread of angles and
// no reprojection threshold to speak of, only the angle removes anything.
TEST_F(IncrementalSfmTest, PointsWhoseRaysComeUnderTheMinimumAngleLeaveTheSolver) {
  SfmOptions o = TestOptions();
  o.min_angle_deg = 8.0;  // consecutive views are 6 degrees apart around the box.
  o.max_error_px = 1000.0;
  IncrementalSfm sfm(o);
  sfm.SetCalibration(Calibration());
  int removed = 0;
  for (int i = 0; i < kShortRun; ++i) {
    const SfmViewReport r = sfm.AddView(sequence_->names[i], View(i));
    ASSERT_FALSE(r.update.failed) << r.update.message;
    removed += r.observations_removed;
    const SfmReconstruction rec = sfm.Reconstruction();
    int narrow = 0;
    for (const SfmReconstruction::Point& p : rec.points) {
      double widest = 0.0;
      for (size_t a = 0; a < p.observations.size(); ++a) {
        for (size_t b = a + 1; b < p.observations.size(); ++b) {
          const Eigen::Vector3d u = Centre(rec.views[p.observations[a].image].cam_from_world) - p.X;
          const Eigen::Vector3d v = Centre(rec.views[p.observations[b].image].cam_from_world) - p.X;
          widest = std::max(widest, std::acos(std::clamp(u.dot(v) / (u.norm() * v.norm()), -1.0, 1.0)));
        }
      }
      narrow += widest * 180.0 / M_PI < o.min_angle_deg - 1e-9 ? 1 : 0;
    }
    EXPECT_EQ(narrow, 0) << r.name << ": points whose rays are under " << o.min_angle_deg << " degrees apart";
  }
  EXPECT_GT(removed, 0) << "no ray came under the angle: the test does not cover the filter";
}

// SfmOptions::ignore_two_view_tracks: the points no third view checks stay
// in the solver online and leave it at Finish, so the model holds none of
// them, fewer points than the same run keeping them, and the clean run's
// pose bounds.
TEST_F(IncrementalSfmTest, IgnoredTwoViewTracksLeaveTheModelAtFinish) {
  size_t points[2] = {0, 0};
  for (bool ignore : {false, true}) {
    SCOPED_TRACE(ignore ? "ignored" : "kept");
    SfmOptions o = TestOptions();
    o.ignore_two_view_tracks = ignore;
    IncrementalSfm sfm(o);
    sfm.SetCalibration(Calibration());
    AddShortRun(&sfm);
    const internal::SfmInspector inspect(sfm);
    const int before = inspect.two_view_points();
    EXPECT_GT(before, 0) << "no two-view track: the test does not cover them";
    ASSERT_TRUE(sfm.Finish().IsSolutionUsable());
    if (ignore) {
      EXPECT_EQ(sfm.two_view_points_removed(), before);
      EXPECT_EQ(inspect.two_view_points(), 0);
    } else {
      EXPECT_EQ(sfm.two_view_points_removed(), 0);
      EXPECT_EQ(inspect.two_view_points(), before);
    }
    const SfmReconstruction rec = sfm.Reconstruction();
    points[ignore ? 1 : 0] = rec.points.size();
    double rotation_deg = 0.0, centre_m = 0.0;
    Compare(rec, &rotation_deg, &centre_m);
    std::printf("%s: %d two-view points, %zu points in the model, rotation %.3f deg, centres %.4f m\n",
                ignore ? "ignored" : "kept", before, rec.points.size(), rotation_deg, centre_m);
    EXPECT_LT(rotation_deg, kMaxRotationDeg);
    EXPECT_LT(centre_m, kMaxCentreM);
  }
  EXPECT_LT(points[1], points[0]);
}

// Guided matching: with a window of one view, tracks end where a match to
// the previous view is missed; projecting the map into each registered view
// continues them. It must find observations, give longer tracks than the
// same run without it, and keep the clean run's bounds.
TEST_F(IncrementalSfmTest, GuidedMatchingContinuesTracksPastTheWindow) {
  double track[2] = {0.0, 0.0};
  for (bool guided : {false, true}) {
    SCOPED_TRACE(guided ? "guided" : "window only");
    SfmOptions o = TestOptions();
    o.window = 1;
    o.guided_matching = guided;
    const std::unique_ptr<IncrementalSfm> run = SeededRun(o);
    IncrementalSfm& sfm = *run;
    int found = 0;
    for (int i = 0; i < kShortRun; ++i) {
      const SfmViewReport r = sfm.AddView(sequence_->names[i], View(i));
      ASSERT_TRUE(i == 0 || r.registered) << r.name << ": " << r.message;
      found += r.observations_guided;
    }
    if (guided) {
      EXPECT_GT(found, 0);
    } else {
      EXPECT_EQ(found, 0);
    }
    ASSERT_TRUE(sfm.Finish().IsSolutionUsable());
    const SfmReconstruction rec = sfm.Reconstruction();
    size_t observations = 0;
    for (const SfmReconstruction::Point& p : rec.points) observations += p.observations.size();
    track[guided ? 1 : 0] = static_cast<double>(observations) / rec.points.size();
    double rotation_deg = 0.0, centre_m = 0.0;
    Compare(rec, &rotation_deg, &centre_m);
    std::printf("%s: %d guided observations, %.3f per point, rotation %.3f deg, centres %.4f m\n",
                guided ? "guided" : "window only", found, track[guided ? 1 : 0], rotation_deg, centre_m);
    EXPECT_LT(rotation_deg, kMaxRotationDeg);
    EXPECT_LT(centre_m, kMaxCentreM);
  }
  EXPECT_GT(track[1], track[0]);
}

// A track broken by missed matches makes the same place two points; a view
// that matches both halves joins them (MergePoints). Views 3 and 4 lose
// their matches with views 0-2 for every even keypoint of theirs, so a place
// whose keypoints in both are even gets a second point from views 3-4. View
// 5 (window 3) matches view 2 again: its tracks meet both points, which
// merge. Guided matching is off: it would give views 3 and 4 their old
// points back before any second point is made.
TEST_F(IncrementalSfmTest, PointsOfATrackBrokenByMissedMatchesMergeWhenAViewMatchesBoth) {
  int merged[2] = {0, 0};
  for (bool broken : {false, true}) {
    SCOPED_TRACE(broken ? "broken" : "whole");
    SfmOptions o = TestOptions();
    o.window = 3;
    o.guided_matching = false;
    o.loop_candidates = 0;
    const std::unique_ptr<IncrementalSfm> run = SeededRun(o);
    IncrementalSfm& sfm = *run;
    int dropped = 0;
    if (broken) {
      internal::SfmTestHooks(&sfm).SetMatchFilter([&](int a, int b, FeatureMatches* matches) {
        if (a > 2 || (b != 3 && b != 4)) return;
        const size_t before = matches->size();
        matches->erase(std::remove_if(matches->begin(), matches->end(), [](const auto& m) { return m.second % 2 == 0; }),
                       matches->end());
        dropped += static_cast<int>(before - matches->size());
      });
    }
    for (int i = 0; i < 6; ++i) {
      const SfmViewReport r = sfm.AddView(sequence_->names[i], View(i));
      ASSERT_TRUE(i == 0 || r.registered) << r.name << ": " << r.message;
      if (i < 5) {
        EXPECT_EQ(r.points_merged, 0) << r.name << ": nothing links the halves before view 5";
      } else {
        merged[broken ? 1 : 0] = r.points_merged;
      }
    }
    ASSERT_TRUE(sfm.Finish().IsSolutionUsable());
    const SfmReconstruction rec = sfm.Reconstruction();
    for (const SfmReconstruction::Point& p : rec.points) {
      std::vector<int> images;
      for (const auto& ob : p.observations) images.push_back(ob.image);
      std::sort(images.begin(), images.end());
      EXPECT_EQ(std::adjacent_find(images.begin(), images.end()), images.end()) << "a point sees an image twice";
    }
    double rotation_deg = 0.0, centre_m = 0.0;
    Compare(rec, &rotation_deg, &centre_m);
    std::printf("%s: %d matches dropped, %d points merged at view 5, rotation %.3f deg, centres %.4f m\n",
                broken ? "broken" : "whole", dropped, merged[broken ? 1 : 0], rotation_deg, centre_m);
    EXPECT_LT(rotation_deg, kMaxRotationDeg);
    EXPECT_LT(centre_m, kMaxCentreM);
  }
  EXPECT_GT(merged[1], 20) << "the broken tracks' second points should merge back";
  EXPECT_GT(merged[1], 4 * merged[0] + 10);
}

// A view that returns to where the sequence started (rendered a second time,
// 0.1 m higher) is matched by appearance with the views that saw the place
// first, beyond a window of one view, and shares more points with them than
// without loop detection, which matches nothing beyond the window. (Every
// view of this scene sees the same box, so views a few steps back are loop
// candidates too: they overlap.)
TEST_F(IncrementalSfmTest, AViewThatRevisitsTheStartIsMatchedWithTheViewsThatSawIt) {
  SyntheticSequenceOptions again;
  again.num_views = 8;
  again.arc_deg = 42.0;
  again.height_m = 1.3;
  Result<SyntheticSequence> second = RenderSyntheticSequence(again);
  ASSERT_TRUE(second.ok()) << second.status().message();
  constexpr int kRevisited = 1, kRevisit = 6;
  int shared[2] = {0, 0};
  for (int candidates : {0, 2}) {
    SCOPED_TRACE("loop_candidates " + std::to_string(candidates));
    SfmOptions o = TestOptions();
    o.window = 1;
    o.loop_candidates = candidates;
    const std::unique_ptr<IncrementalSfm> run = SeededRun(o);
    IncrementalSfm& sfm = *run;
    for (int i = 0; i < kRevisit; ++i) {
      const SfmViewReport r = sfm.AddView(sequence_->names[i], View(i));
      ASSERT_TRUE(i == 0 || r.registered) << r.name << ": " << r.message;
      for (int v : r.loop_views) EXPECT_LT(v, i - 1) << r.name;
    }
    const SfmViewReport r = sfm.AddView("revisit.png", second->images[kRevisited]);
    ASSERT_TRUE(r.registered) << r.message;
    std::printf("loop_candidates %d: %d points merged on return\n", candidates, r.points_merged);
    if (candidates == 0) {
      EXPECT_TRUE(r.loop_views.empty());
    } else {
      ASSERT_EQ(r.loop_views.size(), 2u);
      // Whether the window carried a second point of the place along to meet
      // (and merge) is down to detection and RANSAC draws, so merging is
      // checked where the second points are made on purpose
      // (PointsOfATrackBrokenByMissedMatchesMergeWhenAViewMatchesBoth).
      // The window matched view 5 only; the place is views 0-2.
      for (int v : r.loop_views) EXPECT_LE(v, 2);
    }
    ASSERT_TRUE(sfm.Finish().IsSolutionUsable());
    const SfmReconstruction rec = sfm.Reconstruction();
    int& both = shared[candidates > 0 ? 1 : 0];
    for (const SfmReconstruction::Point& p : rec.points) {
      bool start = false, back = false;
      for (const auto& ob : p.observations) {
        start = start || ob.image == kRevisited;
        back = back || ob.image == kRevisit;
      }
      both += start && back ? 1 : 0;
    }
    std::printf("loop_candidates %d: loop views of the revisit %zu, %d points seen from view %d and on return\n",
                candidates, r.loop_views.size(), both, kRevisited);
  }
  EXPECT_GT(shared[1], shared[0] + 100);
}

// With PnP out of reach (no view may register by it), every view after the
// first pair takes its relative pose from an essential matrix and its
// baseline from the points it sees; RISE then reaches the same bounds.
TEST_F(IncrementalSfmTest, RegistersByRelativePoseWhenPnpCannot) {
  SfmOptions o = TestOptions();
  o.pnp_min_inliers = 1000000;
  o.pnp_min_confirmed_inliers = 1000000;
  IncrementalSfm sfm(o);
  sfm.SetCalibration(Calibration());
  const std::vector<SfmViewReport> reports = AddShortRun(&sfm);
  const internal::SfmInspector inspect(sfm);
  for (int i = 2; i < kShortRun; ++i) {
    const internal::PnpRegistration* pnp = inspect.last_pnp(i);
    const internal::RelativeRegistration* relative = inspect.last_relative(i);
    ASSERT_NE(pnp, nullptr) << i;
    ASSERT_NE(relative, nullptr) << i;
    EXPECT_EQ(pnp->failure, internal::RegistrationFailure::kTooFewCorrespondences) << i;
    EXPECT_EQ(relative->failure, internal::RegistrationFailure::kNone) << i;
    EXPECT_TRUE(relative->tried.empty()) << i;  // the partner with most inliers held.
    EXPECT_GE(relative->partner, 0) << i;
    EXPECT_LT(relative->partner, i) << i;
    EXPECT_EQ(relative->baseline, internal::BaselineSource::kNearPoints) << i;
    EXPECT_GE(relative->support, internal::kMinScaleSupport) << i;
    EXPECT_EQ(reports[i].message, internal::Message(*relative));
  }
  EXPECT_TRUE(sfm.Finish().IsSolutionUsable());
  double rotation_deg = 0.0, centre_m = 0.0;
  Compare(sfm.Reconstruction(), &rotation_deg, &centre_m);
  EXPECT_LT(rotation_deg, kMaxRotationDeg);
  EXPECT_LT(centre_m, kMaxCentreM);
}

// Off, the same views stay unregistered: nothing else registers them.
TEST_F(IncrementalSfmTest, WithoutRelativeRegistrationTooFewInliersDoNotRegister) {
  SfmOptions o = TestOptions();
  o.pnp_min_inliers = 1000000;
  o.pnp_min_confirmed_inliers = 1000000;
  o.relative_registration = false;
  IncrementalSfm sfm(o);
  sfm.SetCalibration(Calibration());
  for (int i = 0; i < kShortRun; ++i) {
    const SfmViewReport r = sfm.AddView(sequence_->names[i], View(i));
    if (i < 2) continue;
    const internal::SfmInspector inspect(sfm);
    const internal::PnpRegistration* pnp = inspect.last_pnp(i);
    const internal::RelativeRegistration* relative = inspect.last_relative(i);
    ASSERT_NE(pnp, nullptr) << i;
    ASSERT_NE(relative, nullptr) << i;
    EXPECT_EQ(pnp->failure, internal::RegistrationFailure::kTooFewCorrespondences) << i;
    EXPECT_LT(pnp->correspondences, o.pnp_min_confirmed_inliers) << i;
    EXPECT_EQ(relative->failure, internal::RegistrationFailure::kRelativeDisabled) << i;
    EXPECT_EQ(r.message, internal::NotRegisteredMessage(*pnp, *relative));
  }
  EXPECT_EQ(sfm.num_registered(), 2);
}

// A PnP pose with fewer inliers than pnp_min_inliers registers when an
// essential matrix gives the same rotation, and the result names that view.
TEST_F(IncrementalSfmTest, FewPnpInliersRegisterWhenAnEssentialMatrixConfirmsTheRotation) {
  SfmOptions o = TestOptions();
  o.pnp_min_inliers = 1000000;
  o.relative_registration = false;
  IncrementalSfm sfm(o);
  sfm.SetCalibration(Calibration());
  const std::vector<SfmViewReport> reports = AddShortRun(&sfm);
  const internal::SfmInspector inspect(sfm);
  for (int i = 2; i < kShortRun; ++i) {
    const internal::PnpRegistration* pnp = inspect.last_pnp(i);
    ASSERT_NE(pnp, nullptr) << i;
    EXPECT_EQ(pnp->failure, internal::RegistrationFailure::kNone) << i;
    EXPECT_GE(pnp->inliers, o.pnp_min_confirmed_inliers) << i;
    EXPECT_GE(pnp->confirmed_by, 0) << i;
    EXPECT_LT(pnp->confirmed_by, i) << i;
    EXPECT_EQ(inspect.last_relative(i), nullptr) << i;  // never needed.
    EXPECT_EQ(reports[i].message, internal::Message(*pnp));
  }
}

TEST_F(IncrementalSfmTest, GuessedIntrinsicsAreRefined) {
  SfmOptions o = TestOptions();
  o.refine_intrinsics = IntrinsicsRefinement::kFocal;
  IncrementalSfm sfm(o);  // no calibration: f guessed as 1.2 * 640 = 768 px; the truth is 500.
  for (int i = 0; i < static_cast<int>(sequence_->images.size()); ++i) sfm.AddView(sequence_->names[i], View(i));
  sfm.Finish();
  const SfmReconstruction rec = sfm.Reconstruction();
  EXPECT_EQ(sfm.num_registered(), static_cast<int>(sequence_->images.size()));
  ASSERT_EQ(rec.cameras.size(), 1u);
  EXPECT_NEAR(rec.cameras[0].intrinsics[0], sequence_->intrinsics[0], 0.02 * sequence_->intrinsics[0]);
}

TEST_F(IncrementalSfmTest, BadViewsAreReportedAndSkipped) {
  IncrementalSfm sfm(TestOptions());
  sfm.SetCalibration(Calibration());
  EXPECT_FALSE(sfm.AddView(sequence_->names[0], View(0)).skipped);
  const Image blank(sequence_->width, sequence_->height, 3, 128);
  const SfmViewReport b = sfm.AddView("blank.png", blank);
  EXPECT_TRUE(b.skipped);
  EXPECT_NE(b.message.find("features"), std::string::npos) << b.message;
  const SfmViewReport t = sfm.AddView("tiny.png", Image(8, 8, 3, 0));
  EXPECT_TRUE(t.skipped);
  EXPECT_NE(t.message.find("too small"), std::string::npos) << t.message;
  const SfmViewReport e = sfm.AddView("empty.png", Image());
  EXPECT_TRUE(e.skipped);
  const SfmViewReport u = sfm.SkipView("corrupt.jpg", "corrupt.jpg: not an image OpenCV can decode");
  EXPECT_TRUE(u.skipped);
  EXPECT_EQ(u.view, 4);
  // A view of another size than the calibration's (and another aspect) is skipped too.
  Image wide(400, 100, 3);
  for (size_t i = 0; i < wide.data.size(); ++i) wide.data[i] = static_cast<uint8_t>(10 * (1 + i % 3));  // BGR 10, 20, 30
  const SfmViewReport w = sfm.AddView("wide.png", wide);
  EXPECT_TRUE(w.skipped);
  // The sequence still reconstructs around them.
  for (int i = 1; i < 4; ++i) EXPECT_TRUE(sfm.AddView(sequence_->names[i], View(i)).registered) << i;
  sfm.Finish();
  EXPECT_EQ(sfm.num_registered(), 4);
  EXPECT_EQ(sfm.Reconstruction().views.size(), 9u);
}

// A calibration file need not give the image size; the camera then takes the
// images' (COLMAP's cameras.txt needs it).
TEST_F(IncrementalSfmTest, CalibrationWithoutImageSizeTakesTheImages) {
  CameraCalibration k = Calibration();
  k.image_width = k.image_height = 0;
  IncrementalSfm sfm(TestOptions());
  sfm.SetCalibration(k);
  for (int i = 0; i < 3; ++i) sfm.AddView(sequence_->names[i], View(i));
  sfm.Finish();
  const SfmReconstruction rec = sfm.Reconstruction();
  ASSERT_EQ(rec.cameras.size(), 1u);
  EXPECT_EQ(rec.cameras[0].width, sequence_->width);
  EXPECT_EQ(rec.cameras[0].height, sequence_->height);
  EXPECT_EQ(sfm.num_registered(), 3);
  EXPECT_TRUE(ValidateColmapModel(ToColmapModel(rec)).ok());
}

TEST_F(IncrementalSfmTest, ExportsAgreeWithTheReconstruction) {
  IncrementalSfm sfm(TestOptions());
  sfm.SetCalibration(Calibration());
  for (int i = 0; i < 4; ++i) sfm.AddView(sequence_->names[i], View(i));
  sfm.Finish();
  const SfmReconstruction rec = sfm.Reconstruction();
  const ColmapModel colmap = ToColmapModel(rec);
  EXPECT_TRUE(ValidateColmapModel(colmap).ok()) << ValidateColmapModel(colmap).message();
  EXPECT_EQ(colmap.images.size(), 4u);
  EXPECT_EQ(colmap.points.size(), rec.points.size());
  // BAL: the same geometry on an ideal camera, so its cost at the exported
  // values is the reconstruction's (squared pixel errors; no distortion here).
  const BalProblem bal = ToBalProblem(rec);
  EXPECT_EQ(bal.num_cameras(), 4);
  Problem problem;
  AddBalToProblem(bal, RobustKernel(), &problem);
  double ss = 0.0;
  for (const SfmReconstruction::Point& p : rec.points) {
    for (const SfmReconstruction::Observation& ob : p.observations) ss += ob.error_px * ob.error_px;
  }
  EXPECT_NEAR(problem.Cost(), 0.5 * ss, 1e-6 * ss + 1e-9);
}

}  // namespace
}  // namespace rise
