// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_SFM_FEATURES_H_
#define RISE_SFM_FEATURES_H_

#include <array>
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "rise/core/status.h"
#include "rise/sfm/calibration.h"
#include "rise/sfm/image.h"

namespace rise {

// kSift: VLFeat's SIFT with COLMAP's extraction defaults (more repeatable
// keypoints than OpenCV's, docs/benchmarks.md); kOpenCvSift: OpenCV's SIFT
// with its defaults. Both give float descriptors on OpenCV's scale.
enum class FeatureType { kSift, kOrb, kAkaze, kOpenCvSift };
const char* FeatureTypeName(FeatureType type);
// "sift" | "orb" | "akaze" | "opencv-sift"; InvalidArgument naming the value otherwise.
Result<FeatureType> ParseFeatureType(const std::string& name);

struct FeatureOptions {
  FeatureType type = FeatureType::kSift;
  // Kept per image: ORB's and AKAZE's strongest keypoints; SIFT's largest
  // scales, counted in locations with all their orientations (COLMAP's
  // max_num_features), so a SIFT view may hold more keypoints than this.
  int max_features = 8000;
  // Detect on a copy resized so that max(width, height) <= max_dim (0: full
  // size). COLMAP's max_image_size: SIFT's pyramid takes about 360 bytes per
  // detected pixel, so a 24-megapixel photo at full size would need 9 GB.
  int max_dim = 3200;
  Status Validate() const;
};

// One descriptor per row, contiguous, row-major: SIFT's are float (128
// columns), ORB's and AKAZE's binary (bytes of bits, compared by Hamming
// distance). A class rather than a plain struct because the element type
// decides which storage holds the values; the library views either as a
// cv::Mat without a copy.
class DescriptorMatrix {
 public:
  enum class Type { kFloat32, kUint8 };

  DescriptorMatrix() = default;
  // rows x cols zeros of `type`; negative sizes are taken as 0.
  DescriptorMatrix(int rows, int cols, Type type);

  int rows() const { return rows_; }
  int cols() const { return cols_; }
  Type type() const { return type_; }
  bool empty() const { return rows_ == 0 || cols_ == 0; }
  size_t element_size() const { return type_ == Type::kFloat32 ? sizeof(float) : sizeof(uint8_t); }
  size_t row_bytes() const { return static_cast<size_t>(cols_) * element_size(); }
  // The whole matrix (rows() * row_bytes() bytes), whichever the type.
  const void* data() const;
  void* mutable_data();
  // Row r as floats (type kFloat32) or bytes (kUint8); checked with RISE_DCHECK.
  const float* float_row(int r) const;
  float* mutable_float_row(int r);
  const uint8_t* uint8_row(int r) const;
  uint8_t* mutable_uint8_row(int r);
  // Row r := row `from_row` of `from` (same type and columns; RISE_DCHECK).
  void CopyRow(int r, const DescriptorMatrix& from, int from_row);
  // The given rows, in that order.
  DescriptorMatrix Rows(const std::vector<int>& rows) const;

 private:
  int rows_ = 0, cols_ = 0;
  Type type_ = Type::kUint8;
  std::vector<float> floats_;   // kFloat32.
  std::vector<uint8_t> bytes_;  // kUint8.
};

// One neighbour found by FeatureIndex::Knn (OpenCV's DMatch without OpenCV).
struct DescriptorMatch {
  int query = -1;         // row of the queries.
  int train = -1;         // row of the indexed descriptors.
  float distance = 0.0f;  // L2 for float descriptors, Hamming for binary ones.
};

// One view's features. Keypoints are in the original image's OpenCV pixels
// even when detection ran on a downscaled copy, so that calibrations, outputs
// and thresholds all refer to the images as given.
struct ViewFeatures {
  int width = 0, height = 0;  // the image as given.
  double detection_scale = 1.0;  // detection image size / given size.
  std::vector<Eigen::Vector2d> keypoints;
  std::vector<std::array<std::uint8_t, 3>> colors;  // RGB at each keypoint.
  DescriptorMatrix descriptors;  // one row per keypoint.
  FeatureType type = FeatureType::kSift;
};

// Reads an image with OpenCV; errors name the file (unreadable, not an image,
// empty) instead of returning an empty image. A JPEG that ends before its
// end-of-image marker, or a PNG before its IEND chunk, is refused too: libjpeg
// would decode it with a grey band, and both decoders print unattributed
// messages on stderr. Grey, BGR and BGRA files keep their channels; deeper
// samples (16-bit, float) are stretched from their min..max to 0..255.
Result<Image> ReadImage(const std::filesystem::path& path);

// Whether a file name has an image extension ReadImage is meant for (jpg,
// jpeg, png, bmp, tif, tiff, pgm, ppm, pnm, webp; any case).
bool IsImageFile(const std::filesystem::path& path);
// The image files of a folder in name order (what `rise sfm FOLDER` reads);
// IoError when the folder cannot be listed, InvalidArgument when it holds none.
Result<std::vector<std::filesystem::path>> ListImages(const std::filesystem::path& folder);

// Detects and describes features. A blank image yields no features (not an
// error); an image smaller than 16 x 16 pixels, or one that fails
// Image::Validate, is InvalidArgument.
Result<ViewFeatures> DetectFeatures(const Image& image, const FeatureOptions& options);

// Threads OpenCV may use for detection and matching, process-wide
// (cv::setNumThreads); results do not depend on it.
void SetFeatureThreads(int num_threads);

struct MatchOptions {
  double ratio = 0.8;   // Lowe's test: best < ratio * second best.
  bool mutual = true;   // keep only pairs that are each other's best.
};

// Putative matches (index in a, index in b).
using FeatureMatches = std::vector<std::pair<int, int>>;
FeatureMatches MatchFeatures(const ViewFeatures& a, const ViewFeatures& b, const MatchOptions& options);

// One view's descriptors indexed once (FLANN kd-trees for float descriptors,
// brute-force Hamming for binary ones), so that a view matched against many
// others is not indexed again for each pair. The index keeps what it needs:
// `features` may go away after construction.
class FeatureIndex {
 public:
  explicit FeatureIndex(const ViewFeatures& features);
  ~FeatureIndex();
  FeatureIndex(const FeatureIndex&) = delete;
  FeatureIndex& operator=(const FeatureIndex&) = delete;

  // The k nearest neighbours here of each row of `queries`, best first, one
  // list per query (train: our row). Nothing when either side is empty or
  // the queries' type or width differ from the indexed descriptors'.
  void Knn(const DescriptorMatrix& queries, int k, std::vector<std::vector<DescriptorMatch>>* out) const;
  bool empty() const;

 private:
  struct Matcher;  // OpenCV's matcher, kept out of this header.
  std::unique_ptr<Matcher> matcher_;
  DescriptorMatrix::Type type_ = DescriptorMatrix::Type::kUint8;
  int cols_ = 0;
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
