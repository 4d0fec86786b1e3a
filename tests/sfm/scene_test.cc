// SPDX-License-Identifier: BSD-3-Clause
// Scene::ExtendTracks on three registered views with exact geometry and
// keypoints placed at chosen distances from their projections: how far a
// keypoint may be to join a point depends on whether its view is the one
// just registered (admit_max_error_px, COLMAP's abs_pose_max_error) or an
// earlier one (max_error_px, complete_max_reproj_error).
#include "sfm/scene.h"

#include <memory>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <gtest/gtest.h>

#include "rise/core/camera.h"

namespace rise::internal {
namespace {

constexpr int kWidth = 640, kHeight = 480;

class SceneTest : public testing::Test {
 protected:
  SceneTest() {
    o_.refine_intrinsics = IntrinsicsRefinement::kNone;
    scene_ = std::make_unique<Scene>(o_);
    CameraCalibration calib;
    calib.intrinsics << 500.0, 500.0, 320.0, 240.0, 0.0, 0.0, 0.0, 0.0, 0.0;
    calib.image_width = kWidth;
    calib.image_height = kHeight;
    scene_->cameras.SetCalibration(calib);
    std::string error;
    const int camera = scene_->cameras.CameraFor(kWidth, kHeight, 0.0, &error);
    EXPECT_GE(camera, 0) << error;
    for (int v = 0; v < 3; ++v) {
      View view;
      view.name = "view" + std::to_string(v);
      view.usable = true;
      view.camera = camera;
      view.features.width = kWidth;
      view.features.height = kHeight;
      scene_->views.push_back(std::move(view));
      // Cameras 1 m apart along x, looking down +z at points 6 m away.
      Vector6d pose = Vector6d::Zero();
      pose[3] = -1.0 * v;
      poses_.push_back(pose);
    }
  }

  // A keypoint in `view` `offset_px` to the right of X's projection.
  int Keypoint(int view, const Eigen::Vector3d& X, double offset_px) {
    double px[2];
    EXPECT_TRUE(ProjectPinholeRadTan(poses_[view].data(), scene_->cameras.calibration(0).intrinsics.data(), X.data(),
                                     px, nullptr, nullptr, nullptr));
    ViewFeatures& f = scene_->views[view].features;
    f.keypoints.emplace_back(px[0] + offset_px, px[1]);
    f.colors.push_back({{0, 0, 0}});
    return static_cast<int>(f.keypoints.size()) - 1;
  }

  // Registers the three views; their keypoints are final by then.
  void Register() {
    for (int v = 0; v < 3; ++v) {
      View& view = scene_->views[v];
      view.point_of.assign(view.features.keypoints.size(), -1);
      scene_->AddPose(v, poses_[v], /*gauge=*/v == 0);
    }
  }
  // A point at X observed by `seen` (view, keypoint).
  int AddPoint(const Eigen::Vector3d& X, const std::vector<std::pair<int, int>>& seen) {
    Point p;
    p.var = scene_->solver.AddVariable(Manifold::kEuclidean, VariableRole::kPoint, X.data(), 3);
    scene_->points.push_back(p);
    const int id = static_cast<int>(scene_->points.size()) - 1;
    for (const auto& [view, keypoint] : seen) scene_->AddObservation(id, view, keypoint);
    return id;
  }
  bool Observes(int point, int view, int keypoint) const {
    return scene_->views[view].point_of[keypoint] == point;
  }

  SfmOptions o_;
  std::unique_ptr<Scene> scene_;
  std::vector<Vector6d> poses_;
};

TEST_F(SceneTest, ANewViewsKeypointJoinsWithinTheAdmitThresholdAnEarlierViewsWithinTheFilters) {
  ASSERT_TRUE(o_.remove_outliers);
  ASSERT_GT(o_.admit_max_error_px, 8.0);
  ASSERT_LT(o_.max_error_px, 8.0);
  ASSERT_GT(o_.max_error_px, 3.0);
  const Eigen::Vector3d A(0.5, 0.2, 6.0), B(1.0, -0.3, 6.5), C(1.5, 0.4, 5.5), D(0.8, 0.0, 7.0);
  // A is seen by views 0 and 1; view 2, the new one, has its keypoint 8 px off.
  const int a0 = Keypoint(0, A, 0.0), a1 = Keypoint(1, A, 0.0), a2 = Keypoint(2, A, 8.0);
  // B and C are seen by views 0 and 2; the earlier view 1 has theirs 8 and 3 px off.
  const int b0 = Keypoint(0, B, 0.0), b2 = Keypoint(2, B, 0.0), b1 = Keypoint(1, B, 8.0);
  const int c0 = Keypoint(0, C, 0.0), c2 = Keypoint(2, C, 0.0), c1 = Keypoint(1, C, 3.0);
  // D's track has no point yet.
  const int d0 = Keypoint(0, D, 0.0), d1 = Keypoint(1, D, 0.0);
  Register();
  const int pa = AddPoint(A, {{0, a0}, {1, a1}});
  const int pb = AddPoint(B, {{0, b0}, {2, b2}});
  const int pc = AddPoint(C, {{0, c0}, {2, c2}});
  scene_->builder.AddMatches(0, 1, {{a0, a1}, {b0, b1}, {c0, c1}, {d0, d1}});
  scene_->builder.AddMatches(1, 2, {{a1, a2}});
  scene_->builder.AddMatches(0, 2, {{b0, b2}, {c0, c2}});
  scene_->RebuildTracks();
  const int points_before = static_cast<int>(scene_->points.size());

  // Completion only (Finish's rounds): nothing is new, so 4 px for every view.
  EXPECT_EQ(scene_->ExtendTracks(/*new_view=*/-1, /*create_points=*/false), 1);
  EXPECT_TRUE(Observes(pc, 1, c1));
  EXPECT_FALSE(Observes(pa, 2, a2));
  EXPECT_FALSE(Observes(pb, 1, b1));
  EXPECT_EQ(static_cast<int>(scene_->points.size()), points_before) << "completion made a point";

  // View 2 just registered: its keypoint joins at 8 px, view 1's does not,
  // and D's track makes a point.
  EXPECT_EQ(scene_->ExtendTracks(/*new_view=*/2, /*create_points=*/true), 1 + 2);
  EXPECT_TRUE(Observes(pa, 2, a2));
  EXPECT_FALSE(Observes(pb, 1, b1));
  ASSERT_EQ(static_cast<int>(scene_->points.size()), points_before + 1);
  EXPECT_TRUE(Observes(points_before, 0, d0));
  EXPECT_TRUE(Observes(points_before, 1, d1));

  // Without the filter nothing is admitted loosely: the solver would keep it.
  SfmOptions strict = o_;
  strict.remove_outliers = false;
  Scene scene(strict);
  EXPECT_EQ(scene.AdmitErrorPx(), strict.max_error_px);
}

}  // namespace
}  // namespace rise::internal
