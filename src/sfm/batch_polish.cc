// SPDX-License-Identifier: BSD-3-Clause
#include "batch_polish.h"

#include <algorithm>
#include <memory>
#include <vector>

#include <Eigen/Core>

#include "rise/model/pinhole_reprojection_factor.h"
#include "rise/model/problem.h"
#include "rise/solve/batch_solvers.h"

namespace rise::internal {

Summary PolishReconstruction(const RobustKernel& kernel, SfmReconstruction* reconstruction) {
  SfmReconstruction& rec = *reconstruction;
  Problem problem;
  std::vector<int> cam_var(rec.cameras.size()), pose_var(rec.views.size(), -1);
  for (size_t c = 0; c < rec.cameras.size(); ++c) {
    cam_var[c] = problem.AddVariable(
        Manifold::kEuclidean, VariableRole::kIntrinsics, rec.cameras[c].intrinsics.data(), kPinholeIntrinsicsDim);
    problem.SetConstant(cam_var[c], true);
  }
  bool gauge = false;
  for (size_t i = 0; i < rec.views.size(); ++i) {
    if (!rec.views[i].registered) continue;
    pose_var[i] = problem.AddVariable(Manifold::kSe3, VariableRole::kPose, rec.views[i].cam_from_world.data(), 6);
    if (!gauge) problem.SetConstant(pose_var[i], true), gauge = true;
  }
  std::vector<int> point_var(rec.points.size());
  for (size_t p = 0; p < rec.points.size(); ++p) {
    point_var[p] = problem.AddVariable(Manifold::kEuclidean, VariableRole::kPoint, rec.points[p].X.data(), 3);
    for (const SfmReconstruction::Observation& ob : rec.points[p].observations) {
      problem.AddFactor(std::make_unique<PinholeReprojectionFactor>(pose_var[ob.image],
                                                                    cam_var[rec.views[ob.image].camera],
                                                                    point_var[p],
                                                                    rec.views[ob.image].keypoints[ob.keypoint]),
                        kernel);
    }
  }
  DogLegOptions dl;
  const Summary batch = SolveDogLeg(dl, &problem);
  if (!batch.IsSolutionUsable()) return batch;
  for (size_t i = 0; i < rec.views.size(); ++i) {
    if (pose_var[i] >= 0) std::copy_n(problem.values(pose_var[i]), 6, rec.views[i].cam_from_world.data());
  }
  for (size_t p = 0; p < rec.points.size(); ++p) std::copy_n(problem.values(point_var[p]), 3, rec.points[p].X.data());
  for (SfmReconstruction::Point& p : rec.points) {
    for (SfmReconstruction::Observation& ob : p.observations) {
      double px[2];
      const SfmReconstruction::View& im = rec.views[ob.image];
      ob.error_px = ProjectPinholeRadTan(im.cam_from_world.data(),
                                         rec.cameras[im.camera].intrinsics.data(),
                                         p.X.data(),
                                         px,
                                         nullptr,
                                         nullptr,
                                         nullptr)
                        ? (Eigen::Vector2d(px[0], px[1]) - im.keypoints[ob.keypoint]).norm()
                        : -1.0;
    }
  }
  return batch;
}

}  // namespace rise::internal
