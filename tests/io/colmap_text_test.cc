// SPDX-License-Identifier: BSD-3-Clause
// COLMAP text model: write then read gives back every field exactly; the
// written files are COLMAP's format line for line (headers included); a
// hand-written snippet in the format of COLMAP's documentation reads; bad
// files and inconsistent models are errors naming file and line; the
// pinhole-radtan <-> COLMAP camera conversion.
#include "rise/io/colmap_text.h"

#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <string>

#include <gtest/gtest.h>

namespace rise {
namespace {

namespace fs = std::filesystem;

class ColmapTextTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("rise_colmap_text_test_" + std::to_string(std::random_device{}()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  void Write(const std::string& name, const std::string& text) { std::ofstream(dir_ / name) << text; }
  std::string Read(const std::string& name) {
    std::ifstream in(dir_ / name);
    std::stringstream s;
    s << in.rdbuf();
    return s.str();
  }
  fs::path dir_;
};

// Two images of one camera, two 3-D points, one image without observations.
ColmapModel SmallModel() {
  ColmapModel m;
  PinholeIntrinsics k;
  k << 520.25, 519.5, 319.5, 239.5, -0.1, 0.01, 0.001, -0.002, 0.0;
  m.cameras.push_back(ColmapCameraFromPinhole(3, k, 640, 480));
  ColmapImage a;
  a.image_id = 1;
  a.qvec = Eigen::Vector4d(0.9, 0.1, -0.3, 1.0 / 3.0).normalized();
  a.tvec = Eigen::Vector3d(0.1, -2.0 / 3.0, 1e-17);
  a.camera_id = 3;
  a.name = "frame_0001.png";
  a.points2d = {{Eigen::Vector2d(10.5, 20.25), 7}, {Eigen::Vector2d(1.0 / 3.0, 400), -1}, {Eigen::Vector2d(5, 6), 9}};
  ColmapImage b = a;
  b.image_id = 4;
  b.name = "frame_0002.png";
  b.points2d = {{Eigen::Vector2d(11.5, 21.25), 9}, {Eigen::Vector2d(12, 13), 7}};
  ColmapImage c = a;
  c.image_id = 5;
  c.name = "empty.png";
  c.points2d.clear();
  m.images = {a, b, c};
  ColmapPoint3D p;
  p.point3d_id = 7;
  p.xyz = Eigen::Vector3d(1.0 / 7.0, -2.5, 30);
  p.rgb[0] = 255;
  p.rgb[1] = 0;
  p.rgb[2] = 17;
  p.error = 0.4321;
  p.track = {{1, 0}, {4, 1}};
  ColmapPoint3D q = p;
  q.point3d_id = 9;
  q.track = {{1, 2}, {4, 0}};
  m.points = {p, q};
  return m;
}

void ExpectEqual(const ColmapModel& a, const ColmapModel& b) {
  ASSERT_EQ(a.cameras.size(), b.cameras.size());
  for (size_t i = 0; i < a.cameras.size(); ++i) {
    EXPECT_EQ(a.cameras[i].camera_id, b.cameras[i].camera_id);
    EXPECT_EQ(a.cameras[i].model, b.cameras[i].model);
    EXPECT_EQ(a.cameras[i].width, b.cameras[i].width);
    EXPECT_EQ(a.cameras[i].height, b.cameras[i].height);
    EXPECT_EQ(a.cameras[i].params, b.cameras[i].params);
  }
  ASSERT_EQ(a.images.size(), b.images.size());
  for (size_t i = 0; i < a.images.size(); ++i) {
    EXPECT_EQ(a.images[i].image_id, b.images[i].image_id);
    EXPECT_EQ(a.images[i].qvec, b.images[i].qvec);
    EXPECT_EQ(a.images[i].tvec, b.images[i].tvec);
    EXPECT_EQ(a.images[i].camera_id, b.images[i].camera_id);
    EXPECT_EQ(a.images[i].name, b.images[i].name);
    ASSERT_EQ(a.images[i].points2d.size(), b.images[i].points2d.size());
    for (size_t j = 0; j < a.images[i].points2d.size(); ++j) {
      EXPECT_EQ(a.images[i].points2d[j].xy, b.images[i].points2d[j].xy);
      EXPECT_EQ(a.images[i].points2d[j].point3d_id, b.images[i].points2d[j].point3d_id);
    }
  }
  ASSERT_EQ(a.points.size(), b.points.size());
  for (size_t i = 0; i < a.points.size(); ++i) {
    EXPECT_EQ(a.points[i].point3d_id, b.points[i].point3d_id);
    EXPECT_EQ(a.points[i].xyz, b.points[i].xyz);
    for (int c = 0; c < 3; ++c) EXPECT_EQ(a.points[i].rgb[c], b.points[i].rgb[c]);
    EXPECT_EQ(a.points[i].error, b.points[i].error);
    ASSERT_EQ(a.points[i].track.size(), b.points[i].track.size());
    for (size_t j = 0; j < a.points[i].track.size(); ++j) {
      EXPECT_EQ(a.points[i].track[j].image_id, b.points[i].track[j].image_id);
      EXPECT_EQ(a.points[i].track[j].point2d_idx, b.points[i].track[j].point2d_idx);
    }
  }
}

TEST_F(ColmapTextTest, RoundTripIsExact) {
  const ColmapModel model = SmallModel();
  ASSERT_TRUE(ValidateColmapModel(model).ok()) << ValidateColmapModel(model).message();
  const Status written = WriteColmapText(model, dir_);
  ASSERT_TRUE(written.ok()) << written.message();
  const Result<ColmapModel> read = ReadColmapText(dir_);
  ASSERT_TRUE(read.ok()) << read.status().message();
  ExpectEqual(model, *read);
}

TEST_F(ColmapTextTest, WritesColmapsFormatAndHeaders) {
  ASSERT_TRUE(WriteColmapText(SmallModel(), dir_).ok());
  EXPECT_EQ(Read("cameras.txt"),
            "# Camera list with one line of data per camera:\n"
            "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
            "# Number of cameras: 1\n"
            "3 OPENCV 640 480 520.25 519.5 320 240 -0.10000000000000001 0.01 0.001 -0.002\n");
  const std::string images = Read("images.txt");
  EXPECT_EQ(images.substr(0, images.find('\n', images.find("# Number")) + 1),
            "# Image list with two lines of data per image:\n"
            "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n"
            "#   POINTS2D[] as (X, Y, POINT3D_ID)\n"
            "# Number of images: 3, mean observations per image: 1.3333333333333333\n");
  EXPECT_NE(images.find("\n10.5 20.25 7 0.33333333333333331 400 -1 5 6 9\n"), std::string::npos) << images;
  EXPECT_NE(images.find(" 3 empty.png\n\n"), std::string::npos) << images;  // empty POINTS2D line.
  EXPECT_EQ(Read("points3D.txt"),
            "# 3D point list with one line of data per point:\n"
            "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)\n"
            "# Number of points: 2, mean track length: 2\n"
            "7 0.14285714285714285 -2.5 30 255 0 17 0.43209999999999998 1 0 4 1\n"
            "9 0.14285714285714285 -2.5 30 255 0 17 0.43209999999999998 1 2 4 0\n");
}

// The example of colmap.github.io/format.html, made consistent (its ids are excerpts).
TEST_F(ColmapTextTest, ReadsAHandWrittenColmapModel) {
  Write("cameras.txt",
        "# Camera list with one line of data per camera:\n"
        "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
        "# Number of cameras: 3\n"
        "1 SIMPLE_PINHOLE 3072 2304 2559.81 1536 1152\n"
        "2 PINHOLE 3072 2304 2560.56 2560.56 1536 1152\n"
        "3 SIMPLE_RADIAL 3072 2304 2559.69 1536 1152 -0.0218531\n");
  Write("images.txt",
        "# Image list with two lines of data per image:\n"
        "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n"
        "#   POINTS2D[] as (X, Y, POINT3D_ID)\n"
        "# Number of images: 2, mean observations per image: 2\n"
        "1 0.851773 0.0165051 0.503764 -0.142941 -0.737434 1.02973 3.74354 1 P1180141.JPG\n"
        "2362.39 248.498 58396 1784.7 268.254 59027 1784.7 268.254 -1\n"
        "2 0.851773 0.0165051 0.503764 -0.142941 -0.737434 1.02973 3.74354 3 P1180142.JPG\n"
        "1190.83 663.957 58396 1258.77 640.354 59027\r\n");
  Write("points3D.txt",
        "# 3D point list with one line of data per point:\n"
        "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)\n"
        "# Number of points: 2, mean track length: 2\n"
        "58396 1.67241 0.292931 0.609726 115 121 122 1.33927 1 0 2 0\n"
        "\n"
        "59027 2.01848 0.108877 -0.0260841 102 209 250 1.73449 2 1 1 1\n");
  const Result<ColmapModel> m = ReadColmapText(dir_);
  ASSERT_TRUE(m.ok()) << m.status().message();
  ASSERT_EQ(m->cameras.size(), 3u);
  EXPECT_EQ(m->cameras[2].model, "SIMPLE_RADIAL");
  EXPECT_EQ(m->cameras[2].params[3], -0.0218531);
  ASSERT_EQ(m->images.size(), 2u);
  EXPECT_EQ(m->images[0].name, "P1180141.JPG");
  EXPECT_EQ(m->images[0].qvec[2], 0.503764);
  EXPECT_EQ(m->images[0].tvec[2], 3.74354);
  ASSERT_EQ(m->images[0].points2d.size(), 3u);
  EXPECT_EQ(m->images[0].points2d[2].point3d_id, -1);
  EXPECT_EQ(m->images[1].camera_id, 3);
  ASSERT_EQ(m->points.size(), 2u);
  EXPECT_EQ(m->points[1].rgb[1], 209);
  EXPECT_EQ(m->points[1].track[0].image_id, 2);

  const Result<PinholeIntrinsics> k = PinholeFromColmapCamera(m->cameras[2]);
  ASSERT_TRUE(k.ok()) << k.status().message();
  EXPECT_EQ((*k)[0], 2559.69);
  EXPECT_EQ((*k)[1], 2559.69);
  EXPECT_EQ((*k)[2], 1535.5);  // COLMAP's 1536 is OpenCV's 1535.5.
  EXPECT_EQ((*k)[4], -0.0218531);
}

TEST_F(ColmapTextTest, BadFilesNameFileAndLine) {
  const std::string cams = "# c\n1 PINHOLE 640 480 500 500 320 240\n";
  const std::string imgs = "# i\n1 1 0 0 0 0 0 0 1 a.png\n\n";
  const std::string pts = "# p\n";
  struct Case {
    const char* file;
    std::string text;
    const char* expected;
  };
  const Case cases[] = {
      {"cameras.txt", "# c\n\n1 PINHOLE 640 480 500 500 320\n", "cameras.txt:3: camera 1: model PINHOLE has 4 parameters, found 3"},
      {"cameras.txt", "1 KANNALA 640 480 1\n", "cameras.txt:1: unknown camera model 'KANNALA'"},
      {"cameras.txt", "1 PINHOLE 640 480 500 500 320 x\n", "cameras.txt:1: camera 1: a parameter is not a number"},
      {"images.txt", "# i\n1 1 0 0 0 0 0 0 1\n\n", "images.txt:2: expected IMAGE_ID"},
      {"images.txt", "1 1 0 0 0 0 0 0 1 a.png\n", "images.txt:1: image 1: missing its POINTS2D line"},
      {"images.txt", "1 1 0 0 0 0 0 0 1 a.png\n1 2 -1 3 4\n", "images.txt:2: image 1: POINTS2D entry 1"},
      {"images.txt", "1 1 0 0 0 0 0 0 7 a.png\n\n", "CAMERA_ID 7 does not exist"},
      {"images.txt", "1 1 0 0 0 0 0 0 1 a.png\n1 2 5\n", "POINT3D_ID 5 does not exist"},
      {"points3D.txt", "# p\n5 0 0 0 1 2 300 0.5\n", "points3D.txt:2: point 5: colour component 300"},
      {"points3D.txt", "5 0 0 0 1 2 3 0.5 1\n", "points3D.txt:1: point 5: track element 0"},
      {"points3D.txt", "5 0 0 0 1 2 3 0.5 1 0\n", "point 5: track element (1, 0) is not a 2-D point of this 3-D point"},
  };
  for (const Case& c : cases) {
    Write("cameras.txt", cams);
    Write("images.txt", imgs);
    Write("points3D.txt", pts);
    ASSERT_TRUE(ReadColmapText(dir_).ok()) << ReadColmapText(dir_).status().message();
    Write(c.file, c.text);
    const Result<ColmapModel> m = ReadColmapText(dir_);
    ASSERT_FALSE(m.ok()) << c.expected;
    EXPECT_NE(m.status().message().find(c.expected), std::string::npos) << m.status().message();
  }
  fs::remove(dir_ / "points3D.txt");
  const Result<ColmapModel> missing = ReadColmapText(dir_);
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.status().code(), Status::Code::kIoError);
  EXPECT_NE(missing.status().message().find("points3D.txt"), std::string::npos);
}

TEST_F(ColmapTextTest, InvalidModelsAreNotWrittenAndTouchNothing) {
  ColmapModel model = SmallModel();
  model.images[0].name = "has space.png";
  Status s = WriteColmapText(model, dir_);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("whitespace"), std::string::npos) << s.message();
  model = SmallModel();
  model.points[0].track[1].point2d_idx = 0;  // image 4's point 0 belongs to point 9.
  s = WriteColmapText(model, dir_);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("point 7"), std::string::npos) << s.message();
  model = SmallModel();
  model.images[1].image_id = 1;
  EXPECT_FALSE(WriteColmapText(model, dir_).ok());
  EXPECT_TRUE(fs::is_empty(dir_));
  EXPECT_FALSE(WriteColmapText(SmallModel(), dir_ / "absent").ok());
}

TEST(ColmapCameraTest, PinholeConversionPicksTheSmallestModelAndRoundTrips) {
  PinholeIntrinsics k;
  k << 500, 501, 319.5, 239.5, 0, 0, 0, 0, 0;
  ColmapCamera c = ColmapCameraFromPinhole(2, k, 640, 480);
  EXPECT_EQ(c.model, "PINHOLE");
  EXPECT_EQ(c.params, (std::vector<double>{500, 501, 320, 240}));
  EXPECT_EQ(*PinholeFromColmapCamera(c), k);
  k[6] = 0.001;
  c = ColmapCameraFromPinhole(2, k, 640, 480);
  EXPECT_EQ(c.model, "OPENCV");
  EXPECT_EQ(c.params.size(), 8u);
  EXPECT_EQ(*PinholeFromColmapCamera(c), k);
  k[8] = 0.02;
  c = ColmapCameraFromPinhole(2, k, 640, 480);
  EXPECT_EQ(c.model, "FULL_OPENCV");
  EXPECT_EQ(c.params.size(), 12u);
  EXPECT_EQ(*PinholeFromColmapCamera(c), k);
  c.params[10] = 0.5;
  EXPECT_FALSE(PinholeFromColmapCamera(c).ok());
  c.model = "OPENCV_FISHEYE";
  c.params.resize(8);
  EXPECT_FALSE(PinholeFromColmapCamera(c).ok());
}

}  // namespace
}  // namespace rise
