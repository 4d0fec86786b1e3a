// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_SRC_SFM_CAMERAS_H_
#define RISE_SRC_SFM_CAMERAS_H_

#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "rise/model/factor.h"
#include "rise/model/pinhole_reprojection_factor.h"
#include "rise/sfm/calibration.h"
#include "rise/sfm/incremental_sfm.h"
#include "rise/solve/incremental.h"

namespace rise::internal {

// The cameras of one run, one per image size: the calibration (scaled to
// other sizes of its aspect) or a guess, and, once a view of it registers,
// its intrinsics variable in the solver, which holds all 9 intrinsics
// constant or, under IntrinsicsRefinement, only f or (f, k1)
// (ReducedIntrinsicsReprojectionFactor). All views of a camera share it.
class CameraRegistry {
 public:
  explicit CameraRegistry(IntrinsicsRefinement refinement) : refinement_(refinement) {}

  // Every image size then takes this calibration (before the first CameraFor).
  void SetCalibration(const CameraCalibration& calibration);
  // The camera of an image size, added if new; a new one is guessed from the
  // EXIF focal length when there is one (and no calibration), as COLMAP
  // does. -1 with *error set when the size does not fit the calibration.
  int CameraFor(int width, int height, double exif_focal_px, std::string* error);

  // Adds the camera's intrinsics variable to `solver` the first time a view
  // of it registers; later calls keep the one it has.
  void AddVariableOnce(int camera, IncrementalSolver* solver);
  // The camera's current intrinsics: the estimate where refined, else the
  // calibration's (or guess's).
  PinholeIntrinsics Intrinsics(int camera, const Problem& problem) const;
  // The reprojection factor of a keypoint seen by a camera with a variable:
  // full intrinsics (constant) or reduced ones, per the refinement.
  std::unique_ptr<Factor> ObservationFactor(int camera,
                                            int pose_var,
                                            int point_var,
                                            const Eigen::Vector2d& observed_px) const;

  const CameraCalibration& calibration(int camera) const { return cameras_[camera].calibration; }
  int size() const { return static_cast<int>(cameras_.size()); }

 private:
  struct Camera {
    CameraCalibration calibration;
    int var = -1;  // the solver's intrinsics variable; -1 until a view of it registers.
  };

  IntrinsicsRefinement refinement_;
  bool have_calibration_ = false;
  CameraCalibration calibration_;
  std::vector<Camera> cameras_;
};

}  // namespace rise::internal

#endif  // RISE_SRC_SFM_CAMERAS_H_
