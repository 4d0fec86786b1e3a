// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_IO_COLMAP_TEXT_H_
#define RISE_IO_COLMAP_TEXT_H_

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "rise/core/status.h"
#include "rise/io/atomic_file.h"
#include "rise/model/pinhole_reprojection_factor.h"

namespace rise {

// COLMAP's text model (cameras.txt, images.txt, points3D.txt), as documented
// at colmap.github.io/format.html and written by COLMAP 3.8. Ids are COLMAP's
// (arbitrary, unique, not necessarily contiguous). Image coordinates are
// COLMAP's: the top-left pixel's centre is (0.5, 0.5), so an OpenCV pixel u
// is u + 0.5 here (ColmapCameraFromPinhole converts the principal point; the
// caller converts 2-D points).
struct ColmapCamera {
  int camera_id = 0;
  std::string model;           // "PINHOLE", "OPENCV", "FULL_OPENCV", "SIMPLE_PINHOLE", "SIMPLE_RADIAL", "RADIAL".
  int width = 0, height = 0;   // pixels.
  std::vector<double> params;  // in the model's order (PINHOLE: fx fy cx cy; OPENCV: + k1 k2 p1 p2; ...).
};

struct ColmapPoint2D {
  Eigen::Vector2d xy = Eigen::Vector2d::Zero();  // COLMAP pixel coordinates.
  int64_t point3d_id = -1;                       // -1: not part of any 3-D point.
};

struct ColmapImage {
  int image_id = 0;
  // cam_from_world: X_cam = R(q) X_world + t, q = (qw, qx, qy, qz) unit, as COLMAP.
  Eigen::Vector4d qvec = Eigen::Vector4d(1, 0, 0, 0);
  Eigen::Vector3d tvec = Eigen::Vector3d::Zero();
  int camera_id = 0;
  std::string name;  // file name, no whitespace (COLMAP's reader splits on spaces).
  std::vector<ColmapPoint2D> points2d;
};

struct ColmapTrackElement {
  int image_id = 0;
  int point2d_idx = 0;  // index into that image's points2d.
};

struct ColmapPoint3D {
  int64_t point3d_id = 0;
  Eigen::Vector3d xyz = Eigen::Vector3d::Zero();
  uint8_t rgb[3] = {0, 0, 0};
  double error = 0.0;  // mean reprojection error, pixels.
  std::vector<ColmapTrackElement> track;
};

struct ColmapModel {
  std::vector<ColmapCamera> cameras;
  std::vector<ColmapImage> images;
  std::vector<ColmapPoint3D> points;
};

// The COLMAP camera for rise intrinsics (OpenCV pixel convention): PINHOLE if
// there is no distortion, OPENCV if k3 = 0, else FULL_OPENCV (k4..k6 = 0);
// cx, cy shifted by +0.5 into COLMAP's pixel convention.
ColmapCamera ColmapCameraFromPinhole(int camera_id, const PinholeIntrinsics& intrinsics, int width, int height);
// The inverse, for SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL, OPENCV and
// FULL_OPENCV with k4..k6 = 0; InvalidArgument naming the camera otherwise.
Result<PinholeIntrinsics> PinholeFromColmapCamera(const ColmapCamera& camera);

// OK, or what is inconsistent: duplicate ids, a model name COLMAP does not
// know or a wrong parameter count, an image's camera or a 2-D point's 3-D
// point that does not exist, a track element that does not point back, a
// name with whitespace.
Status ValidateColmapModel(const ColmapModel& model);

// Writes cameras.txt, images.txt and points3D.txt into `directory` (which must
// exist) with COLMAP's header comments and number format (17 significant
// digits); all three are published together or none is touched (atomic).
Status WriteColmapText(const ColmapModel& model, const std::filesystem::path& directory);
// Stages the same three files in `transaction` (published by its Commit).
Status StageColmapText(const ColmapModel& model, const std::filesystem::path& directory, FileTransaction* transaction);

// Reads the three files from `directory` (COLMAP's output or WriteColmapText's)
// and validates the model; errors name the file and line.
Result<ColmapModel> ReadColmapText(const std::filesystem::path& directory);

}  // namespace rise

#endif  // RISE_IO_COLMAP_TEXT_H_
