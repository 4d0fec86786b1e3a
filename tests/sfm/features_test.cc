// SPDX-License-Identifier: BSD-3-Clause
// Features on rendered views: the cap, downscaled detection mapped back to
// the given image, matching, and essential-matrix verification against the
// ground-truth relative pose; image reading errors name the file; the
// rise-owned Image and DescriptorMatrix at the API boundary (channel
// layouts, invalid images, an index outliving its features).
#include "rise/sfm/features.h"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <memory>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Geometry>
#include <gtest/gtest.h>
#include <opencv2/core.hpp>
#include <opencv2/features2d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "rise/core/so3.h"
#include "rise/sfm/image.h"
#include "rise/sfm/synthetic_sequence.h"

#include "testing/rendered_sequence.h"

namespace rise {
namespace {

namespace fs = std::filesystem;

class FeaturesTest : public testing::RenderedSequenceTest {
 protected:
  static void SetUpTestSuite() {
    SyntheticSequenceOptions o;
    o.num_views = 2;
    o.arc_deg = 8.0;
    RenderSequence(o);
  }
};

TEST_F(FeaturesTest, EveryDetectorFindsFeaturesWithinTheCap) {
  for (FeatureType type : {FeatureType::kSift, FeatureType::kOrb, FeatureType::kAkaze, FeatureType::kOpenCvSift}) {
    FeatureOptions o;
    o.type = type;
    o.max_features = 400;
    Result<ViewFeatures> f = DetectFeatures(View(0), o);
    ASSERT_TRUE(f.ok()) << f.status().message();
    EXPECT_GT(f->keypoints.size(), 100u) << FeatureTypeName(type);
    // SIFT's cap counts locations (each with all of its orientations).
    std::set<std::pair<double, double>> locations;
    for (const Eigen::Vector2d& k : f->keypoints) locations.insert({k.x(), k.y()});
    EXPECT_LE(locations.size(), 400u) << FeatureTypeName(type);
    if (type == FeatureType::kOrb || type == FeatureType::kAkaze) {
      EXPECT_LE(f->keypoints.size(), 400u) << FeatureTypeName(type);
    }
    EXPECT_EQ(f->descriptors.rows(), static_cast<int>(f->keypoints.size()));
    EXPECT_EQ(f->colors.size(), f->keypoints.size());
    EXPECT_EQ(*ParseFeatureType(FeatureTypeName(type)), type);
  }
  EXPECT_FALSE(ParseFeatureType("surf").ok());
}

// OpenCV SIFT's cap keeps the largest scales (what a view from farther away
// sees), not the strongest responses, which on a large image are fine-scale
// ones. It counts locations, as COLMAP does: a location keeps every
// orientation. (VLFeat's cap: vlfeat_sift_test.)
TEST_F(FeaturesTest, OpenCvSiftCapKeepsTheLargestScalesWithAllTheirOrientations) {
  cv::Mat grey;
  cv::cvtColor(ViewMat(0), grey, cv::COLOR_BGR2GRAY);
  std::vector<cv::KeyPoint> all;
  cv::SIFT::create()->detect(grey, all);
  std::map<std::pair<float, float>, std::pair<float, int>> by_location;  // size, orientations.
  for (const cv::KeyPoint& k : all) {
    auto& [size, orientations] = by_location[{k.pt.x, k.pt.y}];
    size = std::max(size, k.size);
    ++orientations;
  }
  FeatureOptions o;
  o.type = FeatureType::kOpenCvSift;
  o.max_features = 300;
  ASSERT_GT(by_location.size(), 2u * o.max_features);
  ASSERT_LT(by_location.size(), all.size()) << "no location with two orientations: the test does not cover them";
  Result<ViewFeatures> f = DetectFeatures(View(0), o);
  ASSERT_TRUE(f.ok()) << f.status().message();
  std::vector<float> sizes;
  for (const auto& [at, entry] : by_location) sizes.push_back(entry.first);
  std::sort(sizes.begin(), sizes.end(), std::greater<float>());
  const float smallest_kept = sizes[o.max_features - 1];
  // Every kept location is one of SIFT's with a size among the 300 largest,
  // with as many keypoints as SIFT gave it orientations.
  std::map<std::pair<float, float>, int> kept;
  for (const Eigen::Vector2d& k : f->keypoints) {
    std::pair<float, float> at(-1.0f, -1.0f);
    for (const auto& [location, entry] : by_location) {
      if (std::abs(location.first - k.x()) < 1e-3 && std::abs(location.second - k.y()) < 1e-3) at = location;
    }
    ASSERT_GE(at.first, 0.0f) << "not one of SIFT's keypoints: " << k.transpose();
    ++kept[at];
  }
  EXPECT_EQ(kept.size(), 300u);
  EXPECT_GT(f->keypoints.size(), kept.size()) << "some kept location should hold two orientations";
  for (const auto& [at, count] : kept) {
    EXPECT_GE(by_location[at].first, smallest_kept) << at.first << " " << at.second;
    EXPECT_EQ(count, by_location[at].second) << at.first << " " << at.second;
  }
}

TEST_F(FeaturesTest, DownscaledDetectionReportsKeypointsInTheGivenImage) {
  FeatureOptions full, half;
  full.max_features = half.max_features = 1000;
  half.max_dim = sequence_->width / 2;
  Result<ViewFeatures> a = DetectFeatures(View(0), full);
  Result<ViewFeatures> b = DetectFeatures(View(0), half);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(b->width, sequence_->width);
  EXPECT_NEAR(b->detection_scale, 0.5, 1e-3);
  // Most half-size keypoints lie within 2 px of a full-size one.
  int close = 0;
  for (const Eigen::Vector2d& k : b->keypoints) {
    double best = 1e9;
    for (const Eigen::Vector2d& q : a->keypoints) best = std::min(best, (k - q).norm());
    close += best < 2.0 ? 1 : 0;
    EXPECT_GE(k.x(), -0.5);
    EXPECT_LE(k.x(), sequence_->width - 0.5);
  }
  EXPECT_GT(close, static_cast<int>(b->keypoints.size()) / 2);
}

// A minimal sample's essential matrix fits its own noise; refitted to all
// of its inliers (LO-RANSAC, as COLMAP verifies) it keeps nearly every
// match the true geometry explains at the threshold, and no gross outlier.
TEST(VerifyMatchesTest, KeepsTheMatchesTheTrueGeometryExplains) {
  const double f = 1000.0, w = 1280.0, h = 960.0, sigma = 1.2;
  CameraCalibration k;
  k.intrinsics << f, f, 0.5 * (w - 1), 0.5 * (h - 1), 0, 0, 0, 0, 0;
  const Eigen::Matrix3d R = AngleAxisToRotationMatrix(Eigen::Vector3d(0.02, -0.15, 0.01));
  const Eigen::Vector3d t(1.0, 0.05, 0.1);  // b_from_a: X_b = R X_a + t.
  cv::RNG rng(7);
  ViewFeatures a, b;
  a.width = b.width = static_cast<int>(w);
  a.height = b.height = static_cast<int>(h);
  auto project = [&](const Eigen::Vector3d& X) {
    return Eigen::Vector2d(f * X.x() / X.z() + k.intrinsics[2], f * X.y() / X.z() + k.intrinsics[3]);
  };
  FeatureMatches m;
  std::vector<bool> wrong;
  while (a.keypoints.size() < 800) {
    const Eigen::Vector3d X(rng.uniform(-4.0, 4.0), rng.uniform(-3.0, 3.0), rng.uniform(6.0, 14.0));
    const Eigen::Vector2d pa = project(X), pb = project(R * X + t);
    auto inside = [&](const Eigen::Vector2d& p) { return p.x() >= 0 && p.x() <= w && p.y() >= 0 && p.y() <= h; };
    if (!inside(pa) || !inside(pb)) continue;
    const bool outlier = a.keypoints.size() % 5 == 0;  // a fifth of the matches are wrong.
    a.keypoints.push_back(pa + Eigen::Vector2d(rng.gaussian(sigma), rng.gaussian(sigma)));
    b.keypoints.push_back(outlier ? Eigen::Vector2d(rng.uniform(0.0, w), rng.uniform(0.0, h))
                                  : Eigen::Vector2d(pb + Eigen::Vector2d(rng.gaussian(sigma), rng.gaussian(sigma))));
    m.emplace_back(static_cast<int>(a.keypoints.size()) - 1, static_cast<int>(b.keypoints.size()) - 1);
    wrong.push_back(outlier);
  }
  // Sampson distance in pixels under the true E = [t]x R.
  Eigen::Matrix3d tx;
  tx << 0, -t.z(), t.y(), t.z(), 0, -t.x(), -t.y(), t.x(), 0;
  const Eigen::Matrix3d E = tx * R;
  auto true_error = [&](int i) {
    auto ray = [&](const Eigen::Vector2d& p) {
      return Eigen::Vector3d((p.x() - k.intrinsics[2]) / f, (p.y() - k.intrinsics[3]) / f, 1.0);
    };
    const Eigen::Vector3d xa = ray(a.keypoints[i]), xb = ray(b.keypoints[i]);
    const Eigen::Vector3d Ea = E * xa, Etb = E.transpose() * xb;
    return f * std::abs(xb.dot(Ea)) / std::sqrt(Ea.head<2>().squaredNorm() + Etb.head<2>().squaredNorm());
  };
  const VerifyOptions options;
  const TwoViewGeometry g = VerifyMatches(a, b, m, &k, &k, options);
  ASSERT_EQ(g.model, TwoViewGeometry::Model::kEssential);
  std::set<int> kept;
  for (const auto& [i, j] : g.inliers) kept.insert(i);
  int explained = 0, explained_kept = 0;
  for (size_t i = 0; i < m.size(); ++i) {
    const int q = static_cast<int>(i);
    if (true_error(q) <= options.max_error_px) ++explained, explained_kept += kept.count(q) ? 1 : 0;
    if (kept.count(q)) {
      EXPECT_LT(true_error(q), 1.5 * options.max_error_px) << "match " << q << (wrong[i] ? " (wrong)" : "");
    }
  }
  EXPECT_GE(explained_kept, 0.98 * explained) << explained_kept << " of " << explained;
  EXPECT_LT(RotationMatrixToAngleAxis(g.R.transpose() * R).norm() * 180.0 / M_PI, 0.1);
}

TEST_F(FeaturesTest, EssentialMatrixRecoversTheRelativePose) {
  FeatureOptions o;
  o.max_features = 2000;
  Result<ViewFeatures> a = DetectFeatures(View(0), o);
  Result<ViewFeatures> b = DetectFeatures(View(1), o);
  ASSERT_TRUE(a.ok() && b.ok());
  const FeatureMatches m = MatchFeatures(*a, *b, MatchOptions());
  EXPECT_GT(m.size(), 300u);
  CameraCalibration k;
  k.intrinsics = sequence_->intrinsics;
  const TwoViewGeometry g = VerifyMatches(*a, *b, m, &k, &k, VerifyOptions());
  ASSERT_EQ(g.model, TwoViewGeometry::Model::kEssential);
  EXPECT_GT(g.inliers.size(), 0.8 * m.size());
  // Ground truth b_from_a = T_b T_a^-1.
  const Eigen::Matrix3d Ra = AngleAxisToRotationMatrix(sequence_->cam_from_world[0].head<3>());
  const Eigen::Matrix3d Rb = AngleAxisToRotationMatrix(sequence_->cam_from_world[1].head<3>());
  const Eigen::Vector3d ta = sequence_->cam_from_world[0].tail<3>(), tb = sequence_->cam_from_world[1].tail<3>();
  const Eigen::Matrix3d R = Rb * Ra.transpose();
  const Eigen::Vector3d t = (tb - R * ta).normalized();
  EXPECT_LT(RotationMatrixToAngleAxis(g.R.transpose() * R).norm() * 180.0 / M_PI, 0.2);
  EXPECT_LT(std::acos(std::clamp(g.t.dot(t), -1.0, 1.0)) * 180.0 / M_PI, 2.0);
  // Without calibration: a fundamental matrix, no pose.
  EXPECT_EQ(VerifyMatches(*a, *b, m, nullptr, nullptr, VerifyOptions()).model, TwoViewGeometry::Model::kFundamental);
  // Too few matches: no model.
  const FeatureMatches few(m.begin(), m.begin() + 10);
  EXPECT_EQ(VerifyMatches(*a, *b, few, &k, &k, VerifyOptions()).model, TwoViewGeometry::Model::kNone);
}

TEST(ReadImageTest, ErrorsNameTheFile) {
  const fs::path dir = fs::temp_directory_path() / ("rise_features_test_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const fs::path junk = dir / "junk.jpg";
  std::ofstream(junk) << "not a jpeg";
  const Result<Image> a = ReadImage(junk);
  ASSERT_FALSE(a.ok());
  EXPECT_NE(a.status().message().find("junk.jpg"), std::string::npos) << a.status().message();
  const Result<Image> b = ReadImage(dir / "missing.png");
  ASSERT_FALSE(b.ok());
  EXPECT_NE(b.status().message().find("missing.png"), std::string::npos) << b.status().message();
  fs::remove_all(dir);
}

// libjpeg decodes a truncated JPEG with a grey band and prints "Premature end
// of JPEG file" without a file name; rise refuses it, naming the file. Bytes
// after the end marker (a motion photo's video) are fine.
TEST(ReadImageTest, TruncatedJpegIsRefusedAndTrailingDataIsNot) {
  const fs::path dir = fs::temp_directory_path() / ("rise_features_jpeg_test_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  cv::Mat image(120, 160, CV_8UC3);
  cv::randu(image, 0, 255);
  std::vector<unsigned char> jpeg;
  ASSERT_TRUE(cv::imencode(".jpg", image, jpeg));
  const auto write = [&](const std::string& name, const std::vector<unsigned char>& bytes) {
    std::ofstream(dir / name, std::ios::binary).write(reinterpret_cast<const char*>(bytes.data()), bytes.size());
    return dir / name;
  };
  const Result<Image> whole = ReadImage(write("whole.jpg", jpeg));
  ASSERT_TRUE(whole.ok()) << whole.status().message();
  EXPECT_EQ(whole->width, 160);
  EXPECT_EQ(whole->height, 120);
  EXPECT_EQ(whole->channels, 3);
  std::vector<unsigned char> trailing = jpeg;
  for (int k = 0; k < 100; ++k) trailing.push_back(static_cast<unsigned char>(k));
  EXPECT_TRUE(ReadImage(write("trailing.jpg", trailing)).ok());
  for (const size_t keep : {jpeg.size() / 2, jpeg.size() - 2, size_t{200}}) {
    const std::vector<unsigned char> cut(jpeg.begin(), jpeg.begin() + keep);
    const Result<Image> r = ReadImage(write("cut.jpg", cut));
    ASSERT_FALSE(r.ok()) << keep << " bytes";
    EXPECT_NE(r.status().message().find("cut.jpg: truncated JPEG"), std::string::npos) << r.status().message();
  }
  // The same for PNG (libpng prints "Read Error" and OpenCV returns nothing).
  std::vector<unsigned char> png;
  ASSERT_TRUE(cv::imencode(".png", image, png));
  EXPECT_TRUE(ReadImage(write("whole.png", png)).ok());
  const std::vector<unsigned char> cut_png(png.begin(), png.begin() + png.size() / 2);
  const Result<Image> p = ReadImage(write("cut.png", cut_png));
  ASSERT_FALSE(p.ok());
  EXPECT_NE(p.status().message().find("cut.png: truncated PNG"), std::string::npos) << p.status().message();
  fs::remove_all(dir);
}

// The same pixels as grey, BGR or BGRA give the same keypoints and
// descriptors: DetectFeatures converts every layout to the grey OpenCV's
// own conversion gives.
TEST_F(FeaturesTest, ChannelLayoutsGiveTheSameFeatures) {
  const cv::Mat bgr = ViewMat(0);
  cv::Mat grey_mat, bgra_mat;
  cv::cvtColor(bgr, grey_mat, cv::COLOR_BGR2GRAY);
  cv::cvtColor(bgr, bgra_mat, cv::COLOR_BGR2BGRA);
  Image grey(grey_mat.cols, grey_mat.rows, 1), bgra(bgra_mat.cols, bgra_mat.rows, 4);
  std::copy(grey_mat.datastart, grey_mat.dataend, grey.data.begin());
  std::copy(bgra_mat.datastart, bgra_mat.dataend, bgra.data.begin());
  FeatureOptions o;
  o.max_features = 500;
  const Result<ViewFeatures> a = DetectFeatures(View(0), o);
  const Result<ViewFeatures> g = DetectFeatures(grey, o);
  const Result<ViewFeatures> c = DetectFeatures(bgra, o);
  ASSERT_TRUE(a.ok() && g.ok() && c.ok());
  ASSERT_GT(a->keypoints.size(), 100u);
  for (const ViewFeatures* f : {&*g, &*c}) {
    ASSERT_EQ(f->keypoints.size(), a->keypoints.size());
    EXPECT_EQ(f->keypoints, a->keypoints);
    ASSERT_EQ(f->descriptors.type(), DescriptorMatrix::Type::kFloat32);
    ASSERT_EQ(f->descriptors.rows(), a->descriptors.rows());
    ASSERT_EQ(f->descriptors.cols(), 128);
    EXPECT_TRUE(std::equal(f->descriptors.float_row(0), f->descriptors.float_row(0) + 128 * f->descriptors.rows(),
                           a->descriptors.float_row(0)));
  }
  EXPECT_EQ(c->colors, a->colors);  // alpha dropped, BGR read as RGB.
  // The colours of a grey image are grey.
  for (const auto& rgb : g->colors) EXPECT_TRUE(rgb[0] == rgb[1] && rgb[1] == rgb[2]);
}

TEST_F(FeaturesTest, InvalidImagesAreErrorsNotAborts) {
  FeatureOptions o;
  Image short_data(64, 64, 3);
  short_data.data.resize(100);
  const Result<ViewFeatures> a = DetectFeatures(short_data, o);
  ASSERT_FALSE(a.ok());
  EXPECT_NE(a.status().message().find("bytes"), std::string::npos) << a.status().message();
  Image two_channels(64, 64, 2);
  const Result<ViewFeatures> b = DetectFeatures(two_channels, o);
  ASSERT_FALSE(b.ok());
  EXPECT_NE(b.status().message().find("channels"), std::string::npos) << b.status().message();
  Image negative;
  negative.width = -3;
  EXPECT_FALSE(negative.Validate().ok());
  EXPECT_TRUE(Image().Validate().ok());
  EXPECT_FALSE(DetectFeatures(Image(), o).ok());
  EXPECT_TRUE(Image(20, 10, 4, 7).Validate().ok());
  EXPECT_EQ(Image(20, 10, 4, 7).data.size(), 800u);
  const Image rgb(20, 10, 3);
  EXPECT_EQ(rgb.pixel(2, 1) - rgb.pixel(0, 0), (1 * 20 + 2) * 3);  // rows of width * channels bytes, no padding
}

// A FeatureIndex keeps what it needs: both matchers (FLANN for SIFT,
// brute-force Hamming for ORB) answer after the features are gone, each row
// finds itself at distance 0, and queries of another type or width find nothing.
TEST_F(FeaturesTest, IndexOutlivesItsFeaturesAndRefusesOtherDescriptors) {
  for (FeatureType type : {FeatureType::kSift, FeatureType::kOrb}) {
    FeatureOptions o;
    o.type = type;
    o.max_features = 300;
    Result<ViewFeatures> f = DetectFeatures(View(0), o);
    ASSERT_TRUE(f.ok()) << f.status().message();
    const DescriptorMatrix queries = f->descriptors;  // a deep copy
    EXPECT_EQ(queries.type(), type == FeatureType::kSift ? DescriptorMatrix::Type::kFloat32
                                                         : DescriptorMatrix::Type::kUint8);
    EXPECT_EQ(queries.cols(), type == FeatureType::kSift ? 128 : 32);
    auto index = std::make_unique<FeatureIndex>(*f);
    f = Status::InvalidArgument("gone");  // frees the features' descriptors
    ASSERT_FALSE(index->empty());
    std::vector<std::vector<DescriptorMatch>> knn;
    index->Knn(queries, 2, &knn);
    ASSERT_EQ(knn.size(), static_cast<size_t>(queries.rows()));
    int self = 0;
    for (size_t q = 0; q < knn.size(); ++q) {
      ASSERT_FALSE(knn[q].empty());
      EXPECT_EQ(knn[q][0].query, static_cast<int>(q));
      EXPECT_EQ(knn[q][0].distance, 0.0f);
      self += knn[q][0].train == static_cast<int>(q) ? 1 : 0;
    }
    // Duplicated descriptors (ORB's at coincident corners) may return the twin.
    EXPECT_GT(self, 0.95 * queries.rows()) << FeatureTypeName(type);
    const DescriptorMatrix other_type(4, queries.cols(), type == FeatureType::kSift ? DescriptorMatrix::Type::kUint8
                                                                                     : DescriptorMatrix::Type::kFloat32);
    index->Knn(other_type, 2, &knn);
    EXPECT_TRUE(knn.empty());
    index->Knn(DescriptorMatrix(4, queries.cols() + 1, queries.type()), 2, &knn);
    EXPECT_TRUE(knn.empty());
  }
  const FeatureIndex empty((ViewFeatures()));
  EXPECT_TRUE(empty.empty());
  std::vector<std::vector<DescriptorMatch>> knn{{DescriptorMatch()}};
  empty.Knn(DescriptorMatrix(2, 128, DescriptorMatrix::Type::kFloat32), 2, &knn);
  EXPECT_TRUE(knn.empty());
}

// ReadImage keeps grey and BGRA as they are and stretches 16-bit samples to
// 8 bits over their range.
TEST(ReadImageTest, ChannelsAndDepths) {
  const fs::path dir = fs::temp_directory_path() / ("rise_features_depth_test_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  cv::Mat grey(20, 30, CV_8UC1, cv::Scalar(77));
  cv::Mat bgra(20, 30, CV_8UC4, cv::Scalar(1, 2, 3, 4));
  cv::Mat deep(20, 30, CV_16UC1, cv::Scalar(1000));
  deep(cv::Rect(0, 0, 10, 20)).setTo(3000);
  ASSERT_TRUE(cv::imwrite((dir / "grey.png").string(), grey));
  ASSERT_TRUE(cv::imwrite((dir / "bgra.png").string(), bgra));
  ASSERT_TRUE(cv::imwrite((dir / "deep.png").string(), deep));
  const Result<Image> g = ReadImage(dir / "grey.png");
  ASSERT_TRUE(g.ok()) << g.status().message();
  EXPECT_EQ(g->channels, 1);
  EXPECT_EQ(g->pixel(5, 5)[0], 77);
  const Result<Image> c = ReadImage(dir / "bgra.png");
  ASSERT_TRUE(c.ok()) << c.status().message();
  ASSERT_EQ(c->channels, 4);
  EXPECT_EQ(std::vector<uint8_t>(c->pixel(29, 19), c->pixel(29, 19) + 4), (std::vector<uint8_t>{1, 2, 3, 4}));
  const Result<Image> d = ReadImage(dir / "deep.png");
  ASSERT_TRUE(d.ok()) << d.status().message();
  ASSERT_EQ(d->channels, 1);
  EXPECT_EQ(d->pixel(0, 0)[0], 255);
  EXPECT_EQ(d->pixel(29, 0)[0], 0);
  EXPECT_TRUE(d->Validate().ok());
  fs::remove_all(dir);
}

TEST(DescriptorMatrixTest, RowsAndCopyRowTakeWholeRowsOfEitherType) {
  for (const DescriptorMatrix::Type type : {DescriptorMatrix::Type::kFloat32, DescriptorMatrix::Type::kUint8}) {
    DescriptorMatrix m(4, 3, type);
    for (int r = 0; r < 4; ++r) {
      for (int c = 0; c < 3; ++c) {
        if (type == DescriptorMatrix::Type::kFloat32) m.mutable_float_row(r)[c] = 10.0f * r + c;
        else m.mutable_uint8_row(r)[c] = static_cast<uint8_t>(10 * r + c);
      }
    }
    const DescriptorMatrix picked = m.Rows({3, 0, 3});
    ASSERT_EQ(picked.rows(), 3);
    ASSERT_EQ(picked.cols(), 3);
    ASSERT_EQ(picked.type(), type);
    DescriptorMatrix one(1, 3, type);
    one.CopyRow(0, m, 2);
    const int expected_rows[] = {3, 0, 3};
    for (int c = 0; c < 3; ++c) {
      for (int r = 0; r < 3; ++r) {
        const double got = type == DescriptorMatrix::Type::kFloat32 ? picked.float_row(r)[c] : picked.uint8_row(r)[c];
        EXPECT_EQ(got, 10.0 * expected_rows[r] + c) << "row " << r << " column " << c;
      }
      const double copied = type == DescriptorMatrix::Type::kFloat32 ? one.float_row(0)[c] : one.uint8_row(0)[c];
      EXPECT_EQ(copied, 20.0 + c);
    }
    EXPECT_EQ(m.Rows({}).rows(), 0);
  }
}

}  // namespace
}  // namespace rise
