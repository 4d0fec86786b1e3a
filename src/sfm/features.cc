// SPDX-License-Identifier: BSD-3-Clause
#include "rise/sfm/features.h"

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <fstream>
#include <iterator>
#include <set>
#include <vector>

#include <Eigen/SVD>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>
#include <opencv2/features2d.hpp>
#include <opencv2/flann.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "rise/core/check.h"
#include "sfm/opencv_views.h"
#include "sfm/vlfeat_sift.h"

namespace rise {
namespace {

bool IsPng(const std::vector<unsigned char>& b) {
  static const unsigned char kSignature[8] = {0x89, 'P', 'N', 'G', 0x0D, 0x0A, 0x1A, 0x0A};
  return b.size() >= 8 && std::equal(kSignature, kSignature + 8, b.begin());
}

// Walks the PNG's chunks (length, type, data, CRC) to IEND; data after it is
// allowed.
bool PngIsComplete(const std::vector<unsigned char>& b) {
  size_t at = 8;
  while (at + 12 <= b.size()) {
    const size_t length = (static_cast<size_t>(b[at]) << 24) | (static_cast<size_t>(b[at + 1]) << 16) |
                          (static_cast<size_t>(b[at + 2]) << 8) | b[at + 3];
    if (length > b.size() - at - 12) return false;
    if (b[at + 4] == 'I' && b[at + 5] == 'E' && b[at + 6] == 'N' && b[at + 7] == 'D') return true;
    at += 12 + length;
  }
  return false;
}

bool IsJpeg(const std::vector<unsigned char>& b) { return b.size() >= 3 && b[0] == 0xFF && b[1] == 0xD8 && b[2] == 0xFF; }

// Walks the JPEG's marker segments (and the entropy-coded data after each
// start of scan) to its end-of-image marker. Data after that marker (a motion
// photo's video, an MPO's second image) is allowed.
bool JpegIsComplete(const std::vector<unsigned char>& b) {
  size_t at = 2;
  const size_t n = b.size();
  while (at < n) {
    if (b[at] != 0xFF) return false;  // not at a marker: corrupt
    while (at < n && b[at] == 0xFF) ++at;  // fill bytes
    if (at >= n) return false;
    const unsigned char marker = b[at++];
    if (marker == 0xD9) return true;                                    // EOI
    if (marker == 0x01 || (marker >= 0xD0 && marker <= 0xD7)) continue;  // no length
    if (at + 2 > n) return false;
    const size_t length = (static_cast<size_t>(b[at]) << 8) | b[at + 1];
    if (length < 2 || at + length > n) return false;
    at += length;
    if (marker == 0xDA) {  // SOS: entropy-coded data until a marker that is not a stuffed 0 or a restart
      while (at + 1 < n && !(b[at] == 0xFF && b[at + 1] != 0x00 && !(b[at + 1] >= 0xD0 && b[at + 1] <= 0xD7))) ++at;
      if (at + 1 >= n) return false;
    }
  }
  return false;
}

constexpr int kMinImageSide = 16;

cv::Mat CameraMatrix(const PinholeIntrinsics& k) {
  return (cv::Mat_<double>(3, 3) << k[0], 0.0, k[2], 0.0, k[1], k[3], 0.0, 0.0, 1.0);
}

cv::Mat Distortion(const PinholeIntrinsics& k) {
  return (cv::Mat_<double>(1, 5) << k[4], k[5], k[6], k[7], k[8]);
}

std::vector<cv::Point2d> ToCv(const std::vector<Eigen::Vector2d>& v) {
  std::vector<cv::Point2d> out;
  out.reserve(v.size());
  for (const Eigen::Vector2d& p : v) out.emplace_back(p.x(), p.y());
  return out;
}

// 8-bit grey and BGR versions of a valid non-empty Image (grey, BGR, BGRA);
// the grey of a grey image and the BGR of a BGR one are views, not copies.
void Normalize(const cv::Mat& eight, cv::Mat* grey, cv::Mat* bgr) {
  if (eight.channels() == 1) {
    *grey = eight;
    cv::cvtColor(eight, *bgr, cv::COLOR_GRAY2BGR);
  } else if (eight.channels() == 4) {
    cv::cvtColor(eight, *bgr, cv::COLOR_BGRA2BGR);
    cv::cvtColor(*bgr, *grey, cv::COLOR_BGR2GRAY);
  } else {
    *bgr = eight;
    cv::cvtColor(eight, *grey, cv::COLOR_BGR2GRAY);
  }
}

// x_b' E x_a of a correspondence and the Sampson denominator (the squared
// gradient of that residual in the four image coordinates), on rays.
struct Epipolar {
  double residual, denominator;
};
Epipolar EpipolarOf(const Eigen::Matrix3d& E, const cv::Point2d& a, const cv::Point2d& b) {
  const Eigen::Vector3d xa(a.x, a.y, 1.0), xb(b.x, b.y, 1.0);
  const Eigen::Vector3d Ea = E * xa, Etb = E.transpose() * xb;
  return {xb.dot(Ea), Ea.head<2>().squaredNorm() + Etb.head<2>().squaredNorm()};
}

// LO-RANSAC's local optimization, as COLMAP's estimator has it: a minimal
// sample's model fits its own noise, so E is refitted to all of its inliers
// (the eight-point equations weighted by the Sampson denominators, projected
// onto essential matrices) and the inliers counted again while that finds
// more. Returns their number; mask marks them. On Berlin's first pair
// OpenCV's model alone kept 68% of the putative matches, COLMAP's 94%.
int RefitEssential(const std::vector<cv::Point2d>& ra, const std::vector<cv::Point2d>& rb, double max_sq,
                   cv::Mat* E_cv, cv::Mat* mask) {
  Eigen::Matrix3d E;
  cv::cv2eigen(*E_cv, E);
  auto inliers_of = [&](const Eigen::Matrix3d& model, std::vector<int>* in) {
    in->clear();
    for (size_t k = 0; k < ra.size(); ++k) {
      const Epipolar e = EpipolarOf(model, ra[k], rb[k]);
      if (e.denominator > 0.0 && e.residual * e.residual / e.denominator <= max_sq) in->push_back(static_cast<int>(k));
    }
  };
  std::vector<int> best;
  inliers_of(E, &best);
  for (int round = 0; round < 10 && best.size() >= 8; ++round) {
    Eigen::Matrix3d model = E;
    for (int reweight = 0; reweight < 3; ++reweight) {
      Eigen::MatrixXd A(best.size(), 9);
      for (size_t i = 0; i < best.size(); ++i) {
        const cv::Point2d& a = ra[best[i]];
        const cv::Point2d& b = rb[best[i]];
        const Eigen::Vector3d xa(a.x, a.y, 1.0), xb(b.x, b.y, 1.0);
        const double d = EpipolarOf(model, a, b).denominator;
        const double w = d > 0.0 ? 1.0 / std::sqrt(d) : 1.0;
        for (int r = 0; r < 3; ++r) {
          for (int c = 0; c < 3; ++c) A(static_cast<Eigen::Index>(i), 3 * r + c) = w * xb[r] * xa[c];
        }
      }
      const Eigen::JacobiSVD<Eigen::MatrixXd> svd(A, Eigen::ComputeFullV);
      const Eigen::VectorXd e = svd.matrixV().col(8);
      Eigen::Matrix3d F;
      F << e[0], e[1], e[2], e[3], e[4], e[5], e[6], e[7], e[8];
      const Eigen::JacobiSVD<Eigen::Matrix3d> p(F, Eigen::ComputeFullU | Eigen::ComputeFullV);
      if (!(p.singularValues()[0] > 0.0)) break;
      model = p.matrixU() * Eigen::Vector3d(1.0, 1.0, 0.0).asDiagonal() * p.matrixV().transpose();
    }
    std::vector<int> in;
    inliers_of(model, &in);
    if (in.size() <= best.size()) break;
    best.swap(in);
    E = model;
  }
  *mask = cv::Mat::zeros(static_cast<int>(ra.size()), 1, CV_8U);
  for (int k : best) mask->at<std::uint8_t>(k) = 1;
  cv::eigen2cv(E, *E_cv);
  return static_cast<int>(best.size());
}

}  // namespace

DescriptorMatrix::DescriptorMatrix(int rows, int cols, Type type)
    : rows_(rows < 0 ? 0 : rows), cols_(cols < 0 ? 0 : cols), type_(type) {
  const size_t n = static_cast<size_t>(rows_) * cols_;
  if (type_ == Type::kFloat32) {
    floats_.assign(n, 0.0f);
  } else {
    bytes_.assign(n, 0);
  }
}

const void* DescriptorMatrix::data() const {
  return type_ == Type::kFloat32 ? static_cast<const void*>(floats_.data()) : static_cast<const void*>(bytes_.data());
}

void* DescriptorMatrix::mutable_data() {
  return type_ == Type::kFloat32 ? static_cast<void*>(floats_.data()) : static_cast<void*>(bytes_.data());
}

const float* DescriptorMatrix::float_row(int r) const {
  RISE_DCHECK(type_ == Type::kFloat32 && r >= 0 && r < rows_) << "row " << r << " of " << rows_;
  return floats_.data() + static_cast<size_t>(r) * cols_;
}

float* DescriptorMatrix::mutable_float_row(int r) {
  RISE_DCHECK(type_ == Type::kFloat32 && r >= 0 && r < rows_) << "row " << r << " of " << rows_;
  return floats_.data() + static_cast<size_t>(r) * cols_;
}

const uint8_t* DescriptorMatrix::uint8_row(int r) const {
  RISE_DCHECK(type_ == Type::kUint8 && r >= 0 && r < rows_) << "row " << r << " of " << rows_;
  return bytes_.data() + static_cast<size_t>(r) * cols_;
}

uint8_t* DescriptorMatrix::mutable_uint8_row(int r) {
  RISE_DCHECK(type_ == Type::kUint8 && r >= 0 && r < rows_) << "row " << r << " of " << rows_;
  return bytes_.data() + static_cast<size_t>(r) * cols_;
}

void DescriptorMatrix::CopyRow(int r, const DescriptorMatrix& from, int from_row) {
  RISE_DCHECK(type_ == from.type_ && cols_ == from.cols_ && r >= 0 && r < rows_ && from_row >= 0 &&
              from_row < from.rows_)
      << "row " << r << " of " << rows_ << " from row " << from_row << " of " << from.rows_;
  const size_t bytes = row_bytes();
  std::memcpy(static_cast<uint8_t*>(mutable_data()) + static_cast<size_t>(r) * bytes,
              static_cast<const uint8_t*>(from.data()) + static_cast<size_t>(from_row) * bytes, bytes);
}

DescriptorMatrix DescriptorMatrix::Rows(const std::vector<int>& rows) const {
  DescriptorMatrix out(static_cast<int>(rows.size()), cols_, type_);
  for (size_t i = 0; i < rows.size(); ++i) out.CopyRow(static_cast<int>(i), *this, rows[i]);
  return out;
}

void SetFeatureThreads(int num_threads) { cv::setNumThreads(num_threads); }

const char* FeatureTypeName(FeatureType type) {
  switch (type) {
    case FeatureType::kSift: return "sift";
    case FeatureType::kOrb: return "orb";
    case FeatureType::kAkaze: return "akaze";
    case FeatureType::kOpenCvSift: return "opencv-sift";
  }
  return "?";
}

Result<FeatureType> ParseFeatureType(const std::string& name) {
  for (FeatureType t : {FeatureType::kSift, FeatureType::kOrb, FeatureType::kAkaze, FeatureType::kOpenCvSift}) {
    if (name == FeatureTypeName(t)) return t;
  }
  return Status::InvalidArgument("features '" + name + "': expected sift, orb, akaze or opencv-sift");
}

Status FeatureOptions::Validate() const {
  if (max_features < 1) return Status::InvalidArgument("max_features " + std::to_string(max_features) + ": must be >= 1");
  if (max_dim != 0 && max_dim < kMinImageSide) {
    return Status::InvalidArgument("max_dim " + std::to_string(max_dim) + ": must be 0 (full size) or >= " +
                                   std::to_string(kMinImageSide));
  }
  return Status::Ok();
}

bool IsImageFile(const std::filesystem::path& path) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
  for (const char* e : {".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff", ".pgm", ".ppm", ".pnm", ".webp"}) {
    if (ext == e) return true;
  }
  return false;
}

Result<std::vector<std::filesystem::path>> ListImages(const std::filesystem::path& folder) {
  std::error_code ec;
  std::vector<std::filesystem::path> files;
  for (const std::filesystem::directory_entry& e : std::filesystem::directory_iterator(folder, ec)) {
    if (e.is_regular_file(ec) && IsImageFile(e.path())) files.push_back(e.path());
  }
  if (ec) return Status::IoError(folder.string() + ": cannot list the folder: " + ec.message());
  std::sort(files.begin(), files.end());
  if (files.empty()) {
    return Status::InvalidArgument(folder.string() + ": no images (jpg, png, bmp, tif, pgm, ppm, webp) in this folder");
  }
  return files;
}

Result<Image> ReadImage(const std::filesystem::path& path) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) {
    return Status::IoError(path.string() + ": not a readable file");
  }
  std::ifstream in(path, std::ios::binary);
  const std::vector<unsigned char> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (!in.is_open() || in.bad()) return Status::IoError(path.string() + ": cannot read: " + std::strerror(errno));
  // Refused before the decoders see them, which would print their own
  // unattributed messages ("Premature end of JPEG file", "libpng error").
  if (IsJpeg(bytes) && !JpegIsComplete(bytes)) {
    return Status::IoError(path.string() + ": truncated JPEG (the file ends before the image's end marker)");
  }
  if (IsPng(bytes) && !PngIsComplete(bytes)) {
    return Status::IoError(path.string() + ": truncated PNG (the file ends before its IEND chunk)");
  }
  cv::Mat image;
  try {
    image = cv::imdecode(bytes, cv::IMREAD_UNCHANGED);
  } catch (const cv::Exception& e) {
    return Status::IoError(path.string() + ": cannot decode the image: " + e.what());
  }
  if (image.empty()) return Status::IoError(path.string() + ": not an image OpenCV can decode (or truncated)");
  Result<Image> out = internal::ImageFromCv(image);
  if (!out.ok()) return Status::IoError(path.string() + ": " + out.status().message());
  return out;
}

Result<ViewFeatures> DetectFeatures(const Image& given, const FeatureOptions& options) {
  if (Status s = options.Validate(); !s.ok()) return s;
  if (given.empty()) return Status::InvalidArgument("empty image");
  if (Status s = given.Validate(); !s.ok()) return s;
  const cv::Mat image = internal::CvView(given);
  if (image.cols < kMinImageSide || image.rows < kMinImageSide) {
    return Status::InvalidArgument("image of " + std::to_string(image.cols) + " x " + std::to_string(image.rows) +
                                   " pixels: too small for features (at least " + std::to_string(kMinImageSide) +
                                   " x " + std::to_string(kMinImageSide) + ")");
  }
  cv::Mat grey, bgr;
  Normalize(image, &grey, &bgr);
  ViewFeatures out;
  out.type = options.type;
  out.width = image.cols;
  out.height = image.rows;
  int w = image.cols, h = image.rows;
  DownscaledSize(image.cols, image.rows, options.max_dim, &w, &h);
  if (w != image.cols || h != image.rows) {
    cv::resize(grey, grey, cv::Size(w, h), 0.0, 0.0, cv::INTER_AREA);
    cv::resize(bgr, bgr, cv::Size(w, h), 0.0, 0.0, cv::INTER_AREA);
  }
  // cv::resize maps pixel centres as u' = s (u + 0.5) - 0.5, per axis.
  const double sx = static_cast<double>(w) / image.cols, sy = static_cast<double>(h) / image.rows;
  out.detection_scale = std::max(sx, sy);

  std::vector<cv::KeyPoint> keypoints;
  cv::Ptr<cv::Feature2D> detector;
  switch (options.type) {
    case FeatureType::kSift: break;
    case FeatureType::kOpenCvSift: detector = cv::SIFT::create(); break;
    case FeatureType::kOrb: detector = cv::ORB::create(options.max_features); break;
    case FeatureType::kAkaze: detector = cv::AKAZE::create(); break;
  }
  cv::Mat descriptors;
  if (options.type == FeatureType::kSift) {
    if (!internal::DetectSiftVlfeat(grey, options.max_features, &keypoints, &descriptors)) {
      return Status::InvalidArgument("image of " + std::to_string(w) + " x " + std::to_string(h) +
                                     " pixels: no memory for SIFT's pyramid (detect on a smaller copy: max_dim)");
    }
  } else if (options.type == FeatureType::kOpenCvSift) {
    // One pass: SIFT's compute() builds the Gaussian pyramid again, which
    // cost more than describing every keypoint (Sceaux, 2832 x 2128: 3.6 s
    // against 5.9 s for detect + compute of 8000, the same descriptors).
    cv::Mat all;
    detector->detectAndCompute(grey, cv::noArray(), keypoints, all);
    if (static_cast<int>(keypoints.size()) > options.max_features) {
      // The largest scales, as COLMAP keeps: on a large image the strongest
      // responses are nearly all fine-scale ones, which another view at a
      // different distance does not see (measured on Sceaux: a close-up's
      // verified matches 43 with the strongest 8000, 369 downscaled).
      std::vector<int> order(keypoints.size());
      for (size_t i = 0; i < order.size(); ++i) order[i] = static_cast<int>(i);
      std::stable_sort(order.begin(), order.end(), [&](int a, int b) {
        const cv::KeyPoint& ka = keypoints[a];
        const cv::KeyPoint& kb = keypoints[b];
        return ka.size != kb.size ? ka.size > kb.size : ka.response > kb.response;
      });
      // The cap counts locations, as COLMAP's max_num_features does (it
      // assigns orientations after choosing): SIFT gives one keypoint per
      // dominant orientation, and a location's keypoints stay together.
      // Counting keypoints kept 6700 locations of a Sceaux image, where
      // COLMAP keeps 9300, and a sixth fewer observations (docs/benchmarks.md).
      std::set<std::pair<float, float>> locations;
      std::vector<int> kept_order;
      for (int i : order) {
        const std::pair<float, float> at(keypoints[i].pt.x, keypoints[i].pt.y);
        if (static_cast<int>(locations.size()) >= options.max_features && locations.count(at) == 0) continue;
        locations.insert(at);
        kept_order.push_back(i);
      }
      order.swap(kept_order);
      std::vector<cv::KeyPoint> kept;
      kept.reserve(order.size());
      descriptors.create(static_cast<int>(order.size()), all.cols, all.type());
      for (size_t i = 0; i < order.size(); ++i) {
        kept.push_back(keypoints[order[i]]);
        all.row(order[i]).copyTo(descriptors.row(static_cast<int>(i)));
      }
      keypoints.swap(kept);
    } else {
      descriptors = all;
    }
  } else {
    detector->detect(grey, keypoints);
    if (static_cast<int>(keypoints.size()) > options.max_features) {
      cv::KeyPointsFilter::retainBest(keypoints, options.max_features);
      keypoints.resize(std::min<size_t>(keypoints.size(), options.max_features));
    }
    detector->compute(grey, keypoints, descriptors);
  }
  out.descriptors = internal::DescriptorsFromCv(descriptors);
  out.keypoints.reserve(keypoints.size());
  out.colors.reserve(keypoints.size());
  for (const cv::KeyPoint& k : keypoints) {
    out.keypoints.emplace_back((k.pt.x + 0.5) / sx - 0.5, (k.pt.y + 0.5) / sy - 0.5);
    const int x = std::clamp(static_cast<int>(std::lround(k.pt.x)), 0, w - 1);
    const int y = std::clamp(static_cast<int>(std::lround(k.pt.y)), 0, h - 1);
    const cv::Vec3b c = bgr.at<cv::Vec3b>(y, x);
    out.colors.push_back({c[2], c[1], c[0]});
  }
  return out;
}

struct FeatureIndex::Matcher {
  // Binary descriptors: a brute-force Hamming matcher.
  cv::Ptr<cv::DescriptorMatcher> matcher;
  // The descriptors searched: neither the brute-force matcher nor FLANN's
  // index copies the matrix it is given, and `features` may go away.
  cv::Mat train;
  // Float descriptors: FLANN's index itself rather than FlannBasedMatcher,
  // whose knnMatch searches on one thread: knnSearch is const, so blocks
  // of queries are searched in parallel (the same trees, the same results).
  std::unique_ptr<cv::flann::Index> flann;
  int indexed = 0;  // rows in the index.
};

FeatureIndex::FeatureIndex(const ViewFeatures& features)
    : type_(features.descriptors.type()), cols_(features.descriptors.cols()) {
  if (features.descriptors.empty()) return;
  matcher_ = std::make_unique<Matcher>();
  if (features.descriptors.type() == DescriptorMatrix::Type::kUint8) {
    matcher_->matcher = cv::makePtr<cv::BFMatcher>(cv::NORM_HAMMING);
    matcher_->train = internal::CvView(features.descriptors).clone();
  } else {
    // Randomized kd-trees: brute force took 2/3 of a KITTI run at 3500 SIFT
    // features per view. cv::flann seeds its RNG, so runs repeat exactly.
    // 32 leaves visited per query: 64 cost 40% more matching on every
    // staged sequence for no registration and no accuracy (KITTI's centres
    // were 0.049% / 0.095% of the path at 64, 0.047% / 0.089% at 32); 16
    // lost a Lund view (docs/benchmarks.md).
    matcher_->train = internal::CvView(features.descriptors).clone();
    matcher_->indexed = matcher_->train.rows;
    matcher_->flann =
        std::make_unique<cv::flann::Index>(matcher_->train, cv::flann::KDTreeIndexParams(4), cvflann::FLANN_DIST_L2);
    return;
  }
  matcher_->matcher->add(std::vector<cv::Mat>{matcher_->train});
  matcher_->matcher->train();
}

FeatureIndex::~FeatureIndex() = default;

bool FeatureIndex::empty() const { return matcher_ == nullptr; }

void FeatureIndex::Knn(const DescriptorMatrix& queries,
                       int k,
                       std::vector<std::vector<DescriptorMatch>>* out) const {
  out->clear();
  if (matcher_ == nullptr || queries.empty() || k < 1 || queries.type() != type_ || queries.cols() != cols_) return;
  if (matcher_->flann != nullptr) {
    const cv::Mat q = internal::CvView(queries);
    const int rows = q.rows, kk = std::min(k, matcher_->indexed);
    cv::Mat indices(rows, kk, CV_32S), dists(rows, kk, CV_32F);
    // Blocks of 256 queries: enough work per task, and the same split
    // whatever the thread count.
    constexpr int kBlock = 256;
    cv::parallel_for_(cv::Range(0, (rows + kBlock - 1) / kBlock), [&](const cv::Range& r) {
      for (int b = r.start; b < r.end; ++b) {
        const int begin = b * kBlock, end = std::min(rows, begin + kBlock);
        cv::Mat block_indices = indices.rowRange(begin, end), block_dists = dists.rowRange(begin, end);
        matcher_->flann->knnSearch(q.rowRange(begin, end), block_indices, block_dists, kk, cv::flann::SearchParams(32));
      }
    });
    out->resize(rows);
    for (int i = 0; i < rows; ++i) {
      (*out)[i].reserve(kk);
      for (int j = 0; j < kk; ++j) {
        const int train = indices.at<int>(i, j);
        // FLANN reports squared L2 distances; FlannBasedMatcher took their roots.
        if (train >= 0) (*out)[i].push_back({i, train, std::sqrt(dists.at<float>(i, j))});
      }
    }
    return;
  }
  std::vector<std::vector<cv::DMatch>> knn;
  matcher_->matcher->knnMatch(internal::CvView(queries), knn, k);
  out->resize(knn.size());
  for (size_t q = 0; q < knn.size(); ++q) {
    (*out)[q].reserve(knn[q].size());
    for (const cv::DMatch& m : knn[q]) (*out)[q].push_back({m.queryIdx, m.trainIdx, m.distance});
  }
}

FeatureMatches MatchFeatures(const ViewFeatures& a, const FeatureIndex& index_a, const ViewFeatures& b,
                             const FeatureIndex& index_b, const MatchOptions& options) {
  FeatureMatches out;
  if (a.descriptors.empty() || b.descriptors.empty() || a.descriptors.type() != b.descriptors.type()) return out;
  std::vector<std::vector<DescriptorMatch>> ab, ba;
  index_b.Knn(a.descriptors, 2, &ab);
  std::vector<std::pair<int, int>> passed;  // (i, j) through the ratio test.
  for (const std::vector<DescriptorMatch>& m : ab) {
    if (m.empty() || m[0].train < 0 || m[0].train >= b.descriptors.rows()) continue;
    if (m.size() > 1 && !(m[0].distance < options.ratio * m[1].distance)) continue;
    passed.emplace_back(m[0].query, m[0].train);
  }
  if (!options.mutual) return passed;
  // The way back is searched only for the features of b that some feature of
  // a chose: a search per query does not depend on the others, and most of
  // b's features are nobody's choice (the second search cost as much as the first).
  std::vector<int> slot(b.descriptors.rows(), -1), rows;
  for (const auto& [i, j] : passed) {
    if (slot[j] < 0) slot[j] = static_cast<int>(rows.size()), rows.push_back(j);
  }
  index_a.Knn(b.descriptors.Rows(rows), 1, &ba);
  for (const auto& [i, j] : passed) {
    const std::vector<DescriptorMatch>& back = ba[slot[j]];
    if (!back.empty() && back[0].train == i) out.emplace_back(i, j);
  }
  return out;
}

FeatureMatches MatchFeatures(const ViewFeatures& a, const ViewFeatures& b, const MatchOptions& options) {
  return MatchFeatures(a, FeatureIndex(a), b, FeatureIndex(b), options);
}

std::vector<Eigen::Vector2d> UndistortToRays(const std::vector<Eigen::Vector2d>& pixels,
                                             const PinholeIntrinsics& intrinsics) {
  std::vector<Eigen::Vector2d> out;
  if (pixels.empty()) return out;
  std::vector<cv::Point2d> rays;
  cv::undistortPoints(ToCv(pixels), rays, CameraMatrix(intrinsics), Distortion(intrinsics), cv::noArray(),
                      cv::noArray(), cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 50, 1e-12));
  out.reserve(rays.size());
  for (const cv::Point2d& r : rays) out.emplace_back(r.x, r.y);
  return out;
}

TwoViewGeometry VerifyMatches(const ViewFeatures& a, const ViewFeatures& b, const FeatureMatches& matches,
                              const CameraCalibration* calib_a, const CameraCalibration* calib_b,
                              const VerifyOptions& options) {
  TwoViewGeometry g;
  if (static_cast<int>(matches.size()) < std::max(options.min_inliers, 8)) return g;
  std::vector<Eigen::Vector2d> pa, pb;
  pa.reserve(matches.size());
  pb.reserve(matches.size());
  for (const auto& [i, j] : matches) pa.push_back(a.keypoints[i]), pb.push_back(b.keypoints[j]);
  cv::Mat mask;
  const bool calibrated = calib_a != nullptr && calib_b != nullptr;
  if (calibrated) {
    const std::vector<cv::Point2d> ra = ToCv(UndistortToRays(pa, calib_a->intrinsics));
    const std::vector<cv::Point2d> rb = ToCv(UndistortToRays(pb, calib_b->intrinsics));
    const double f = 0.25 * (calib_a->intrinsics[0] + calib_a->intrinsics[1] + calib_b->intrinsics[0] +
                             calib_b->intrinsics[1]);
    const cv::Mat I = cv::Mat::eye(3, 3, CV_64F);
    cv::Mat E = cv::findEssentialMat(ra, rb, I, cv::USAC_ACCURATE, options.confidence, options.max_error_px / f, mask);
    if (E.rows < 3 || E.cols != 3) return g;
    E = E.rowRange(0, 3).clone();
    RefitEssential(ra, rb, std::pow(options.max_error_px / f, 2), &E, &mask);
    cv::Mat R, t, pose_mask = mask.clone();
    g.pose_inliers = cv::recoverPose(E, ra, rb, I, R, t, pose_mask);
    g.model = TwoViewGeometry::Model::kEssential;
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) g.R(r, c) = R.at<double>(r, c);
      g.t[r] = t.at<double>(r);
    }
  } else {
    const cv::Mat F = cv::findFundamentalMat(ToCv(pa), ToCv(pb), cv::FM_RANSAC, options.max_error_px,
                                             options.confidence, mask);
    if (F.rows != 3 || F.cols != 3) return g;
    g.model = TwoViewGeometry::Model::kFundamental;
  }
  for (size_t k = 0; k < matches.size(); ++k) {
    if (mask.at<std::uint8_t>(static_cast<int>(k)) != 0) g.inliers.push_back(matches[k]);
  }
  if (static_cast<int>(g.inliers.size()) < options.min_inliers) {
    g = TwoViewGeometry();
  }
  return g;
}

}  // namespace rise
