// SPDX-License-Identifier: BSD-3-Clause
// RenderSyntheticSequence: the same seed gives the same bytes (at any thread
// count), another seed other bytes; red marker discs at known 3-D points
// appear where the ground-truth camera projects them; OpenCV SIFT finds
// hundreds of features per view and ratio-test matches between consecutive
// views agree with the ground-truth epipolar geometry; WriteSyntheticSequence
// writes PNGs, a calibration ReadCalibration reads, and the ground truth.
#include "rise/sfm/synthetic_sequence.h"

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/features2d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "rise/core/so3.h"
#include "rise/model/pinhole_reprojection_factor.h"
#include "rise/sfm/calibration.h"

#include "testing/rendered_sequence.h"

namespace rise {
namespace {

namespace fs = std::filesystem;

// On the box face towards the cameras, the ground, and the back wall.
const std::vector<Eigen::Vector3d> kMarkers = {
    Eigen::Vector3d(0.1, -0.5, 0.6), Eigen::Vector3d(1.0, -1.0, 0.0), Eigen::Vector3d(-1.5, 3.0, 2.0)};

SyntheticSequenceOptions TestOptions() {
  SyntheticSequenceOptions options;
  options.num_views = 3;
  options.arc_deg = 16.0;  // 8 degrees between consecutive views.
  options.num_threads = 2;  // the bytes do not depend on it (checked below); halves the wait.
  options.markers = kMarkers;
  options.marker_radius_m = 0.03;
  return options;
}

class SyntheticSequenceTest : public testing::RenderedSequenceTest {
 protected:
  static void SetUpTestSuite() { RenderSequence(TestOptions()); }
};

TEST_F(SyntheticSequenceTest, HasTheRequestedViewsAndIntrinsics) {
  ASSERT_NE(sequence_, nullptr);
  ASSERT_EQ(sequence_->images.size(), 3u);
  ASSERT_EQ(sequence_->cam_from_world.size(), 3u);
  EXPECT_EQ(sequence_->names[2], "view_002.png");
  PinholeIntrinsics k;
  k << 500, 500, 319.5, 239.5, 0, 0, 0, 0, 0;
  EXPECT_EQ(sequence_->intrinsics, k);
  for (const Image& image : sequence_->images) {
    EXPECT_EQ(image.width, 640);
    EXPECT_EQ(image.height, 480);
    EXPECT_EQ(image.data.size(), 640u * 480u * 3u);
  }
  // Every camera looks at the box centre: it projects to the principal point.
  const Eigen::Vector3d target(0, 0, 0.5);
  for (const Vector6d& pose : sequence_->cam_from_world) {
    Eigen::Vector2d u;
    ASSERT_TRUE(ProjectPinholeRadTan(pose.data(), k.data(), target.data(), u.data(), nullptr, nullptr, nullptr));
    EXPECT_LT((u - Eigen::Vector2d(319.5, 239.5)).norm(), 1e-9);
  }
}

TEST_F(SyntheticSequenceTest, SameSeedSameBytesAtAnyThreadCount) {
  ASSERT_NE(sequence_, nullptr);
  SyntheticSequenceOptions options = TestOptions();
  options.num_views = 2;
  options.arc_deg = 8.0;
  options.width = 160;  // small: determinism does not need the full size, and ASan runs stay short.
  options.height = 120;
  options.focal_px = 125.0;
  options.num_threads = 2;
  const Result<SyntheticSequence> a = RenderSyntheticSequence(options);
  options.num_threads = 1;
  const Result<SyntheticSequence> b = RenderSyntheticSequence(options);
  options.seed = 2;
  const Result<SyntheticSequence> c = RenderSyntheticSequence(options);
  ASSERT_TRUE(a.ok() && b.ok() && c.ok());
  for (int i = 0; i < 2; ++i) {
    EXPECT_EQ(a->images[i].data, b->images[i].data) << "view " << i;
    EXPECT_NE(a->images[i].data, c->images[i].data) << "view " << i;
    EXPECT_EQ(a->cam_from_world[i], c->cam_from_world[i]);
  }
}

// Textures are grey, so R - G = 255 x the marker's coverage of a pixel: the
// coverage-weighted centroid is the projected disc's centroid (for a 3 cm
// disc seen from >= 3 m, the projected centre to < 0.01 px). Coverage comes
// from 2 x 2 samples per pixel, which quantizes the disc's rim: measured
// errors up to 0.08 px, hence 0.15 px; a half-pixel convention slip (pixel
// corners for centres) or a wrong pose would show as >= 0.5 px.
TEST_F(SyntheticSequenceTest, MarkersAppearWhereTheGroundTruthProjectsThem) {
  ASSERT_NE(sequence_, nullptr);
  for (size_t v = 0; v < sequence_->images.size(); ++v) {
    const cv::Mat image = ViewMat(static_cast<int>(v));
    for (size_t m = 0; m < kMarkers.size(); ++m) {
      Eigen::Vector2d u;
      ASSERT_TRUE(ProjectPinholeRadTan(sequence_->cam_from_world[v].data(), sequence_->intrinsics.data(),
                                       kMarkers[m].data(), u.data(), nullptr, nullptr, nullptr));
      double weight = 0.0;
      Eigen::Vector2d centroid = Eigen::Vector2d::Zero();
      const int x0 = static_cast<int>(std::lround(u.x())), y0 = static_cast<int>(std::lround(u.y()));
      for (int y = y0 - 15; y <= y0 + 15; ++y) {
        for (int x = x0 - 15; x <= x0 + 15; ++x) {
          ASSERT_TRUE(x >= 0 && y >= 0 && x < image.cols && y < image.rows) << "marker " << m << " off view " << v;
          const cv::Vec3b p = image.at<cv::Vec3b>(y, x);
          const double c = (p[2] - p[1]) / 255.0;
          weight += c;
          centroid += c * Eigen::Vector2d(x, y);
        }
      }
      ASSERT_GT(weight, 5.0) << "marker " << m << " not visible in view " << v;
      centroid /= weight;
      EXPECT_LT((centroid - u).norm(), 0.15)
          << "marker " << m << " view " << v << ": centroid " << centroid.transpose() << ", projection " << u.transpose();
    }
  }
}

// Symmetric epipolar (Sampson) distance of x2 <-> x1 under F, in pixels.
double SampsonPx(const Eigen::Matrix3d& F, const Eigen::Vector2d& x1, const Eigen::Vector2d& x2) {
  const Eigen::Vector3d a = x1.homogeneous(), b = x2.homogeneous();
  const Eigen::Vector3d Fa = F * a, Ftb = F.transpose() * b;
  const double e = b.dot(Fa);
  return std::abs(e) / std::sqrt(Fa.head<2>().squaredNorm() + Ftb.head<2>().squaredNorm());
}

TEST_F(SyntheticSequenceTest, SiftMatchesAgreeWithTheGroundTruthEpipolarGeometry) {
  ASSERT_NE(sequence_, nullptr);
  const cv::Ptr<cv::SIFT> sift = cv::SIFT::create(1000);  // a cap keeps matching quick.
  std::vector<std::vector<cv::KeyPoint>> keypoints(sequence_->images.size());
  std::vector<cv::Mat> descriptors(sequence_->images.size());
  for (size_t v = 0; v < sequence_->images.size(); ++v) {
    cv::Mat grey;
    cv::cvtColor(ViewMat(static_cast<int>(v)), grey, cv::COLOR_BGR2GRAY);
    sift->detectAndCompute(grey, cv::noArray(), keypoints[v], descriptors[v]);
    EXPECT_GE(keypoints[v].size(), 300u) << "view " << v;
  }
  const Eigen::Matrix3d K = (Eigen::Matrix3d() << 500, 0, 319.5, 0, 500, 239.5, 0, 0, 1).finished();
  const cv::BFMatcher matcher(cv::NORM_L2);
  for (size_t v = 0; v + 1 < sequence_->images.size(); ++v) {
    std::vector<std::vector<cv::DMatch>> knn;
    matcher.knnMatch(descriptors[v], descriptors[v + 1], knn, 2);
    const Vector6d& T1 = sequence_->cam_from_world[v];
    const Vector6d& T2 = sequence_->cam_from_world[v + 1];
    const Eigen::Matrix3d R = AngleAxisToRotationMatrix(T2.head<3>()) * AngleAxisToRotationMatrix(T1.head<3>()).transpose();
    const Eigen::Vector3d t = T2.tail<3>() - R * T1.tail<3>();
    const Eigen::Matrix3d F = K.inverse().transpose() * Hat(t) * R * K.inverse();
    std::vector<double> errors;
    for (const std::vector<cv::DMatch>& m : knn) {
      if (m.size() < 2 || m[0].distance >= 0.8f * m[1].distance) continue;
      const cv::Point2f a = keypoints[v][m[0].queryIdx].pt, b = keypoints[v + 1][m[0].trainIdx].pt;
      errors.push_back(SampsonPx(F, Eigen::Vector2d(a.x, a.y), Eigen::Vector2d(b.x, b.y)));
    }
    ASSERT_GE(errors.size(), 100u) << "views " << v << ", " << v + 1;
    std::sort(errors.begin(), errors.end());
    const double median = errors[errors.size() / 2];
    const double inliers = std::count_if(errors.begin(), errors.end(), [](double e) { return e < 1.0; });
    EXPECT_LT(median, 1.0) << "views " << v << ", " << v + 1;
    EXPECT_GT(inliers / errors.size(), 0.8) << "views " << v << ", " << v + 1;
    std::printf("views %zu-%zu: %zu+%zu features, %zu ratio-test matches, median Sampson %.3f px, %.1f%% < 1 px\n", v,
                v + 1, keypoints[v].size(), keypoints[v + 1].size(), errors.size(), median,
                100.0 * inliers / errors.size());
  }
}

TEST_F(SyntheticSequenceTest, WritesPngsCalibrationAndGroundTruth) {
  ASSERT_NE(sequence_, nullptr);
  const fs::path dir = fs::temp_directory_path() / ("rise_synthetic_sequence_test_" + std::to_string(std::random_device{}()));
  fs::create_directories(dir);
  const Status written = WriteSyntheticSequence(*sequence_, dir);
  ASSERT_TRUE(written.ok()) << written.message();
  for (size_t v = 0; v < sequence_->images.size(); ++v) {
    const cv::Mat png = cv::imread((dir / sequence_->names[v]).string(), cv::IMREAD_COLOR);
    ASSERT_FALSE(png.empty()) << sequence_->names[v];
    EXPECT_EQ(cv::norm(png, ViewMat(static_cast<int>(v)), cv::NORM_INF), 0.0) << sequence_->names[v];
  }
  const Result<CameraCalibration> calibration = ReadCalibration(dir / "calibration.yaml");
  ASSERT_TRUE(calibration.ok()) << calibration.status().message();
  EXPECT_EQ(calibration->intrinsics, sequence_->intrinsics);
  EXPECT_EQ(calibration->image_width, 640);
  EXPECT_EQ(calibration->image_height, 480);

  std::ifstream in(dir / "ground_truth.json");
  const nlohmann::json json = nlohmann::json::parse(in);
  ASSERT_EQ(json["views"].size(), sequence_->images.size());
  for (size_t v = 0; v < sequence_->images.size(); ++v) {
    const nlohmann::json& view = json["views"][v];
    EXPECT_EQ(view["name"], sequence_->names[v]);
    for (int j = 0; j < 6; ++j) EXPECT_EQ(view["cam_from_world"][j].get<double>(), sequence_->cam_from_world[v][j]);
    const Eigen::Vector3d centre(view["center"][0], view["center"][1], view["center"][2]);
    EXPECT_NEAR(centre.z(), 1.2, 1e-12);
    EXPECT_NEAR(std::hypot(centre.x(), centre.y()), 4.0, 1e-12);
  }
  EXPECT_EQ(json["intrinsics"][2].get<double>(), 319.5);
  fs::remove_all(dir);
  EXPECT_FALSE(WriteSyntheticSequence(*sequence_, dir).ok());  // the directory no longer exists.
}

TEST(SyntheticSequenceOptionsTest, ValidateNamesTheField) {
  SyntheticSequenceOptions options;
  EXPECT_TRUE(options.Validate().ok());
  options.radius_m = 0.5;
  const Result<SyntheticSequence> s = RenderSyntheticSequence(options);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.status().message().find("SyntheticSequenceOptions::radius_m = 0.5"), std::string::npos)
      << s.status().message();
  options = SyntheticSequenceOptions();
  options.supersampling = 0;
  EXPECT_FALSE(options.Validate().ok());
  // A forward path must pass beside the box and stop before the wall.
  options = SyntheticSequenceOptions();
  options.path = SyntheticSequenceOptions::Path::kForward;
  EXPECT_TRUE(options.Validate().ok()) << options.Validate().message();
  options.forward_x_m = 0.3;
  EXPECT_NE(options.Validate().message().find("forward_x_m"), std::string::npos);
  options.forward_x_m = 1.2;
  options.num_views = 40;
  EXPECT_NE(options.Validate().message().find("forward_step_m"), std::string::npos);
}

// The forward path: every camera on the line x = forward_x_m, forward_step_m
// apart, looking ahead (+y) and a little down.
TEST(SyntheticSequenceOptionsTest, ForwardPathDrivesAlongY) {
  SyntheticSequenceOptions options;
  options.path = SyntheticSequenceOptions::Path::kForward;
  options.num_views = 3;
  options.width = 64;
  options.height = 48;
  options.focal_px = 50.0;
  options.supersampling = 1;
  const Result<SyntheticSequence> s = RenderSyntheticSequence(options);
  ASSERT_TRUE(s.ok()) << s.status().message();
  for (int i = 0; i < 3; ++i) {
    const Vector6d& pose = s->cam_from_world[i];
    const Eigen::Matrix3d R = AngleAxisToRotationMatrix(pose.head<3>());
    const Eigen::Vector3d centre = -R.transpose() * pose.tail<3>();
    EXPECT_NEAR(centre.x(), options.forward_x_m, 1e-12);
    EXPECT_NEAR(centre.y(), -options.radius_m + options.forward_step_m * i, 1e-12);
    EXPECT_NEAR(centre.z(), options.height_m, 1e-12);
    const Eigen::Vector3d axis = R.row(2).transpose();  // the viewing direction in the world.
    EXPECT_GT(axis.y(), 0.98);
    EXPECT_LT(axis.z(), 0.0);
  }
}

}  // namespace
}  // namespace rise
