// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_SFM_FEATURES_H_
#define RISE_SFM_FEATURES_H_

#include <array>
#include <cstdint>
#include <filesystem>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>
#include <opencv2/features2d.hpp>

#include "rise/core/status.h"
#include "rise/sfm/calibration.h"

namespace rise {

enum class FeatureType { kSift, kOrb, kAkaze };
const char* FeatureTypeName(FeatureType type);
// "sift" | "orb" | "akaze"; InvalidArgument naming the value otherwise.
Result<FeatureType> ParseFeatureType(const std::string& name);

struct FeatureOptions {
  FeatureType type = FeatureType::kSift;
  int max_features = 8000;  // the strongest ones are kept.
  // Detect on a copy resized so that max(width, height) <= max_dim (0: full size).
  int max_dim = 0;
  Status Validate() const;
};

// One view's features. Keypoints are in the original image's OpenCV pixels
// even when detection ran on a downscaled copy, so that calibrations, outputs
// and thresholds all refer to the images as given.
struct ViewFeatures {
  int width = 0, height = 0;  // the image as given.
  double detection_scale = 1.0;  // detection image size / given size.
  std::vector<Eigen::Vector2d> keypoints;
  std::vector<std::array<std::uint8_t, 3>> colors;  // RGB at each keypoint.
  cv::Mat descriptors;                  // one row per keypoint (CV_32F or CV_8U).
  FeatureType type = FeatureType::kSift;
};

// Reads an image with OpenCV; errors name the file (unreadable, not an image,
// empty) instead of returning an empty matrix. A JPEG that ends before its
// end-of-image marker, or a PNG before its IEND chunk, is refused too: libjpeg
// would decode it with a grey band, and both decoders print unattributed
// messages on stderr.

Result<cv::Mat> ReadImage(const std::filesystem::path& path);

// Whether a file name has an image extension ReadImage is meant for (jpg,
// jpeg, png, bmp, tif, tiff, pgm, ppm, pnm, webp; any case).
bool IsImageFile(const std::filesystem::path& path);
// The image files of a folder in name order (what `rise sfm FOLDER` reads);
// IoError when the folder cannot be listed, InvalidArgument when it holds none.
Result<std::vector<std::filesystem::path>> ListImages(const std::filesystem::path& folder);

// Detects and describes features. A blank image yields no features (not an
// error); an image smaller than 16 x 16 pixels is InvalidArgument.
Result<ViewFeatures> DetectFeatures(const cv::Mat& image, const FeatureOptions& options);

struct MatchOptions {
  double ratio = 0.8;   // Lowe's test: best < ratio * second best.
  bool mutual = true;   // keep only pairs that are each other's best.
};

// Putative matches (index in a, index in b).
using FeatureMatches = std::vector<std::pair<int, int>>;
FeatureMatches MatchFeatures(const ViewFeatures& a, const ViewFeatures& b, const MatchOptions& options);

// One view's descriptors indexed once (FLANN kd-trees for float descriptors,
// brute-force Hamming for binary ones), so that a view matched against many
// others is not indexed again for each pair.
class FeatureIndex {
 public:
  explicit FeatureIndex(const ViewFeatures& features);
  // The k nearest neighbours here of each row of `queries` (trainIdx: ours).
  void Knn(const cv::Mat& queries, int k, std::vector<std::vector<cv::DMatch>>* out) const;
  bool empty() const { return matcher_.empty(); }

 private:
  cv::Ptr<cv::DescriptorMatcher> matcher_;
};

// MatchFeatures with both views already indexed.
FeatureMatches MatchFeatures(const ViewFeatures& a, const FeatureIndex& index_a, const ViewFeatures& b,
                             const FeatureIndex& index_b, const MatchOptions& options);

struct VerifyOptions {
  double max_error_px = 4.0;  // RANSAC threshold (COLMAP's default).
  double confidence = 0.999;
  int min_inliers = 15;
};

// The inliers of a geometric model fitted by RANSAC, and the relative pose
// when the model is an essential matrix (b_from_a, |t| = 1).
struct TwoViewGeometry {
  enum class Model { kNone, kEssential, kFundamental };
  Model model = Model::kNone;
  FeatureMatches inliers;
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();  // b_from_a rotation (kEssential).
  Eigen::Vector3d t = Eigen::Vector3d::Zero();      // b_from_a unit translation (kEssential).
  int pose_inliers = 0;  // inliers that triangulate in front of both views.
};

// Essential matrix RANSAC on undistorted rays when both calibrations are
// known (fundamental matrix otherwise, no pose); kNone with fewer than
// options.min_inliers inliers.
TwoViewGeometry VerifyMatches(const ViewFeatures& a, const ViewFeatures& b, const FeatureMatches& matches,
                              const CameraCalibration* calib_a, const CameraCalibration* calib_b,
                              const VerifyOptions& options);

// Undistorted normalized image coordinates (x / z, y / z) of pixels.
std::vector<Eigen::Vector2d> UndistortToRays(const std::vector<Eigen::Vector2d>& pixels,
                                             const PinholeIntrinsics& intrinsics);

}  // namespace rise

#endif  // RISE_SFM_FEATURES_H_
