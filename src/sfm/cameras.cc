// SPDX-License-Identifier: BSD-3-Clause
#include "cameras.h"

#include <cmath>

#include "rise/model/reduced_intrinsics_factor.h"

namespace rise::internal {

void CameraRegistry::SetCalibration(const CameraCalibration& calibration) {
  have_calibration_ = true;
  calibration_ = calibration;
}

int CameraRegistry::CameraFor(int width, int height, double exif_focal_px, std::string* error) {
  if (have_calibration_) {
    if (cameras_.empty()) {
      Camera c;
      c.calibration = calibration_;
      if (c.calibration.image_width <= 0 || c.calibration.image_height <= 0) {
        // A file without image_width / image_height: it belongs to the images given.
        c.calibration.image_width = width;
        c.calibration.image_height = height;
      }
      cameras_.push_back(c);
    }
    const CameraCalibration& k = cameras_[0].calibration;
    if (k.image_width > 0 && (k.image_width != width || k.image_height != height)) {
      Result<CameraCalibration> scaled = ScaleCalibration(calibration_, width, height);
      if (!scaled.ok() ||
          std::abs(static_cast<double>(width) / height - static_cast<double>(k.image_width) / k.image_height) > 0.01) {
        *error = "image of " + std::to_string(width) + " x " + std::to_string(height) +
                 " pixels does not match the calibration's " + std::to_string(k.image_width) + " x " +
                 std::to_string(k.image_height);
        return -1;
      }
      for (size_t i = 0; i < cameras_.size(); ++i) {
        if (cameras_[i].calibration.image_width == width && cameras_[i].calibration.image_height == height) {
          return static_cast<int>(i);
        }
      }
      Camera c;
      c.calibration = *scaled;
      cameras_.push_back(c);
      return static_cast<int>(cameras_.size()) - 1;
    }
    return 0;
  }
  for (size_t i = 0; i < cameras_.size(); ++i) {
    if (cameras_[i].calibration.image_width == width && cameras_[i].calibration.image_height == height) {
      return static_cast<int>(i);
    }
  }
  Camera c;
  c.calibration = exif_focal_px > 0.0 ? GuessIntrinsics(width, height, exif_focal_px) : GuessIntrinsics(width, height);
  cameras_.push_back(c);
  return static_cast<int>(cameras_.size()) - 1;
}

void CameraRegistry::AddVariableOnce(int camera, IncrementalSolver* solver) {
  Camera& cam = cameras_[camera];
  if (cam.var >= 0) return;
  const PinholeIntrinsics& K = cam.calibration.intrinsics;
  switch (refinement_) {
    case IntrinsicsRefinement::kNone:
      cam.var = solver->AddVariable(Manifold::kEuclidean, VariableRole::kIntrinsics, K.data(), kPinholeIntrinsicsDim);
      solver->SetConstant(cam.var, true);
      break;
    case IntrinsicsRefinement::kFocal:
      cam.var = solver->AddVariable(Manifold::kEuclidean, VariableRole::kIntrinsics, K.data(), 1);
      break;
    case IntrinsicsRefinement::kFocalRadial: {
      const double fk[2] = {K[0], K[4]};
      cam.var = solver->AddVariable(Manifold::kEuclidean, VariableRole::kIntrinsics, fk, 2);
      break;
    }
  }
}

PinholeIntrinsics CameraRegistry::Intrinsics(int camera, const Problem& problem) const {
  const Camera& c = cameras_[camera];
  if (c.var < 0 || refinement_ == IntrinsicsRefinement::kNone) return c.calibration.intrinsics;
  PinholeIntrinsics K;
  ReducedIntrinsicsReprojectionFactor::Expand(
      problem.values(c.var), c.calibration.intrinsics, refinement_ == IntrinsicsRefinement::kFocalRadial, &K);
  return K;
}

std::unique_ptr<Factor> CameraRegistry::ObservationFactor(int camera,
                                                          int pose_var,
                                                          int point_var,
                                                          const Eigen::Vector2d& observed_px) const {
  const Camera& cam = cameras_[camera];
  if (refinement_ == IntrinsicsRefinement::kNone) {
    return std::make_unique<PinholeReprojectionFactor>(pose_var, cam.var, point_var, observed_px, 1.0);
  }
  return std::make_unique<ReducedIntrinsicsReprojectionFactor>(pose_var,
                                                               cam.var,
                                                               point_var,
                                                               cam.calibration.intrinsics,
                                                               refinement_ == IntrinsicsRefinement::kFocalRadial,
                                                               observed_px);
}

}  // namespace rise::internal
