// SPDX-License-Identifier: BSD-3-Clause
// IncrementalSfm on synthetic forward motion (issue 12): the scale drift
// stays under a stated bound. Labelled heavy (Release pass only): 16 rendered
// views take minutes under the sanitizers, and incremental_sfm_test runs the
// same code there on the arc.
#include <algorithm>
#include <cmath>
#include <cstdio>

#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "rise/core/so3.h"
#include "rise/sfm/incremental_sfm.h"
#include "rise/sfm/synthetic_sequence.h"

namespace rise {
namespace {

Eigen::Vector3d Centre(const Vector6d& pose) {
  return -AngleAxisToRotationMatrix(pose.head<3>()).transpose() * pose.tail<3>();
}

// Forward motion, where a sequence's scale drifts: 16 views driving straight
// past the box (0.3 m apart, 4.5 m in all). After a similarity alignment of
// the camera centres to the truth, the worst centre error stays under 0.5%
// of the path, and each step's estimated length over its true length (the
// local scale) within 1% of the first step's (measured: 0.07% and 0.3%).
TEST(IncrementalSfmForwardTest, ForwardMotionKeepsItsScaleDriftUnderHalfAPercentOfThePath) {
  SyntheticSequenceOptions so;
  so.path = SyntheticSequenceOptions::Path::kForward;
  so.num_views = 16;
  Result<SyntheticSequence> seq = RenderSyntheticSequence(so);
  ASSERT_TRUE(seq.ok()) << seq.status().message();
  SfmOptions o;
  o.features.max_features = 2000;  // as incremental_sfm_test's TestOptions: fast, and enough.
  o.window = 3;
  IncrementalSfm sfm(o);
  CameraCalibration c;
  c.intrinsics = seq->intrinsics;
  c.image_width = seq->width;
  c.image_height = seq->height;
  sfm.SetCalibration(c);
  // The first views wait for a pair with enough parallax; then each
  // registers as it arrives.
  for (size_t i = 0; i < seq->images.size(); ++i) {
    const SfmViewReport r = sfm.AddView(seq->names[i], seq->images[i]);
    EXPECT_TRUE(i < 3 || r.registered) << r.name << ": " << r.message;
  }
  ASSERT_EQ(sfm.num_registered(), so.num_views);
  ASSERT_TRUE(sfm.Finish().IsSolutionUsable());
  const SfmReconstruction rec = sfm.Reconstruction();
  Eigen::Matrix3Xd est(3, so.num_views), truth(3, so.num_views);
  for (int k = 0; k < so.num_views; ++k) {
    est.col(k) = Centre(rec.views[k].cam_from_world);
    truth.col(k) = Centre(seq->cam_from_world[k]);
  }
  const Eigen::Matrix4d T = Eigen::umeyama(est, truth, true);
  const double path = (truth.col(so.num_views - 1) - truth.col(0)).norm();
  double worst = 0.0;
  for (int k = 0; k < so.num_views; ++k) {
    worst = std::max(worst, ((T * est.col(k).homogeneous()).head<3>() - truth.col(k)).norm());
  }
  const double s = T.topLeftCorner<3, 3>().col(0).norm();
  const double first = s * (est.col(1) - est.col(0)).norm() / (truth.col(1) - truth.col(0)).norm();
  double scale_drift = 0.0;
  for (int k = 1; k + 1 < so.num_views; ++k) {
    const double local = s * (est.col(k + 1) - est.col(k)).norm() / (truth.col(k + 1) - truth.col(k)).norm();
    scale_drift = std::max(scale_drift, std::abs(local / first - 1.0));
  }
  std::printf("forward: worst centre error %.4f m (%.3f%% of the %.2f m path), local scale drift %.3f%%, %zu points\n",
              worst, 100.0 * worst / path, path, 100.0 * scale_drift, rec.points.size());
  EXPECT_LT(worst, 0.005 * path);
  EXPECT_LT(scale_drift, 0.01);
}

}  // namespace
}  // namespace rise
