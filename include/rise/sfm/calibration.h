// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_SFM_CALIBRATION_H_
#define RISE_SFM_CALIBRATION_H_

#include <filesystem>
#include <string>
#include <vector>

#include "rise/core/status.h"
#include "rise/model/pinhole_reprojection_factor.h"

namespace rise {

// A camera's intrinsics in rise's pinhole-radtan model (fx, fy, cx, cy, k1,
// k2, p1, p2, k3; OpenCV's model and pixel convention, pixel centres at
// integers) and, when known, the image size they belong to.
struct CameraCalibration {
  PinholeIntrinsics intrinsics = PinholeIntrinsics::Zero();
  int image_width = 0;   // pixels; 0 = unknown (the file did not say).
  int image_height = 0;  // pixels; 0 = unknown.
};

// Reads an OpenCV FileStorage file (YAML or XML, as written by OpenCV's
// calibration sample): `camera_matrix` (3x3, fx, fy > 0, zero skew) and
// `distortion_coefficients` (k1 k2 p1 p2 [k3 [more]]: 4 entries mean k3 = 0;
// entries past k3 must be zero, rise's model has 5), optional `image_width`
// and `image_height`. Matrices stored as 8- or 16-bit integers (dt u, c, w, s)
// are refused: OpenCV clamps their entries while reading. Errors name the file
// and the missing or invalid node. OpenCV 4.6's parser crashes or hangs on some
// malformed files (docs/fuzzing.md), so it runs in a forked child stopped
// after 10 s; call this before starting threads where that is easy.
Result<CameraCalibration> ReadCalibration(const std::filesystem::path& path);

// What in a calibration that ReadCalibration accepted is still suspect for an
// image of width x height pixels (the calibration's own size when it has one):
// a principal point outside the image, which a calibration of these images
// cannot have unless they were cropped. Empty when nothing is.
std::vector<std::string> CalibrationWarnings(const CameraCalibration& calibration, int width, int height);

// COLMAP's default for an unknown camera: f = 1.2 max(width, height), the
// principal point at the image centre ((width - 1) / 2 in OpenCV's pixel
// convention, COLMAP's width / 2), no distortion. width, height > 0.
CameraCalibration GuessIntrinsics(int width, int height);

// The focal length in pixels that an image's EXIF FocalLengthIn35mmFilm
// gives (over the 35 mm frame's 43.27 mm diagonal, the image's), a first
// guess as COLMAP makes from EXIF. 0 when the file has no such tag (not an
// error: PNGs, video frames, stripped JPEGs, older cameras).
double ExifFocalLengthPx(const std::filesystem::path& image, int width, int height);

// GuessIntrinsics with a known focal length (f > 0), e.g. from EXIF.
CameraCalibration GuessIntrinsics(int width, int height, double focal_px);

// The image size after downscaling so that max(width, height) <= max_dim
// (--max-dim), rounded as cv::resize rounds; unchanged when already small
// enough or max_dim <= 0. width, height > 0.
void DownscaledSize(int width, int height, int max_dim, int* new_width, int* new_height);

// `calibration` for the same camera's images resized to new_width x
// new_height (as cv::resize maps pixel centres): fx, fy scale per axis, and
// c' = s (c + 0.5) - 0.5; distortion is unitless and stays. Needs the image
// size: InvalidArgument if it is unknown or a size is not positive.
Result<CameraCalibration> ScaleCalibration(const CameraCalibration& calibration, int new_width, int new_height);

}  // namespace rise

#endif  // RISE_SFM_CALIBRATION_H_
