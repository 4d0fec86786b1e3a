// SPDX-License-Identifier: BSD-3-Clause
// Features on rendered views: the cap, downscaled detection mapped back to
// the given image, matching, and essential-matrix verification against the
// ground-truth relative pose; image reading errors name the file.
#include "rise/sfm/features.h"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <string>
#include <vector>

#include <Eigen/Geometry>
#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "rise/core/so3.h"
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
  for (FeatureType type : {FeatureType::kSift, FeatureType::kOrb, FeatureType::kAkaze}) {
    FeatureOptions o;
    o.type = type;
    o.max_features = 400;
    Result<ViewFeatures> f = DetectFeatures(View(0), o);
    ASSERT_TRUE(f.ok()) << f.status().message();
    EXPECT_GT(f->keypoints.size(), 100u) << FeatureTypeName(type);
    EXPECT_LE(f->keypoints.size(), 400u) << FeatureTypeName(type);
    EXPECT_EQ(f->descriptors.rows, static_cast<int>(f->keypoints.size()));
    EXPECT_EQ(f->colors.size(), f->keypoints.size());
    EXPECT_EQ(*ParseFeatureType(FeatureTypeName(type)), type);
  }
  EXPECT_FALSE(ParseFeatureType("surf").ok());
}

// SIFT's cap keeps the largest scales (what a view from farther away sees),
// not the strongest responses, which on a large image are fine-scale ones.
TEST_F(FeaturesTest, SiftCapKeepsTheLargestScales) {
  cv::Mat grey;
  cv::cvtColor(View(0), grey, cv::COLOR_BGR2GRAY);
  std::vector<cv::KeyPoint> all;
  cv::SIFT::create()->detect(grey, all);
  FeatureOptions o;
  o.max_features = 300;
  ASSERT_GT(all.size(), 2u * o.max_features);
  Result<ViewFeatures> f = DetectFeatures(View(0), o);
  ASSERT_TRUE(f.ok()) << f.status().message();
  ASSERT_EQ(f->keypoints.size(), 300u);
  std::vector<float> sizes;
  for (const cv::KeyPoint& k : all) sizes.push_back(k.size);
  std::sort(sizes.begin(), sizes.end(), std::greater<float>());
  const float smallest_kept = sizes[o.max_features - 1];
  // Every kept keypoint is one of SIFT's with a size among the 300 largest.
  for (const Eigen::Vector2d& kept : f->keypoints) {
    float size = -1.0f;
    for (const cv::KeyPoint& k : all) {
      if (std::abs(k.pt.x - kept.x()) < 1e-3 && std::abs(k.pt.y - kept.y()) < 1e-3) size = std::max(size, k.size);
    }
    EXPECT_GE(size, smallest_kept) << kept.transpose();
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
  const Result<cv::Mat> a = ReadImage(junk);
  ASSERT_FALSE(a.ok());
  EXPECT_NE(a.status().message().find("junk.jpg"), std::string::npos) << a.status().message();
  const Result<cv::Mat> b = ReadImage(dir / "missing.png");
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
  const Result<cv::Mat> whole = ReadImage(write("whole.jpg", jpeg));
  ASSERT_TRUE(whole.ok()) << whole.status().message();
  EXPECT_EQ(whole->cols, 160);
  std::vector<unsigned char> trailing = jpeg;
  for (int k = 0; k < 100; ++k) trailing.push_back(static_cast<unsigned char>(k));
  EXPECT_TRUE(ReadImage(write("trailing.jpg", trailing)).ok());
  for (const size_t keep : {jpeg.size() / 2, jpeg.size() - 2, size_t{200}}) {
    const std::vector<unsigned char> cut(jpeg.begin(), jpeg.begin() + keep);
    const Result<cv::Mat> r = ReadImage(write("cut.jpg", cut));
    ASSERT_FALSE(r.ok()) << keep << " bytes";
    EXPECT_NE(r.status().message().find("cut.jpg: truncated JPEG"), std::string::npos) << r.status().message();
  }
  // The same for PNG (libpng prints "Read Error" and OpenCV returns nothing).
  std::vector<unsigned char> png;
  ASSERT_TRUE(cv::imencode(".png", image, png));
  EXPECT_TRUE(ReadImage(write("whole.png", png)).ok());
  const std::vector<unsigned char> cut_png(png.begin(), png.begin() + png.size() / 2);
  const Result<cv::Mat> p = ReadImage(write("cut.png", cut_png));
  ASSERT_FALSE(p.ok());
  EXPECT_NE(p.status().message().find("cut.png: truncated PNG"), std::string::npos) << p.status().message();
  fs::remove_all(dir);
}

}  // namespace
}  // namespace rise
