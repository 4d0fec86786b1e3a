// SPDX-License-Identifier: BSD-3-Clause
// ReadCalibration on YAML and XML files written here (as OpenCV's calibration
// sample writes them, and as plain sequences), each missing, wrong-sized,
// unsupported and malformed case with its message; GuessIntrinsics,
// DownscaledSize and ScaleCalibration against cv::resize's pixel mapping.
#include "rise/sfm/calibration.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include <gtest/gtest.h>
#include <libexif/exif-data.h>
#include <opencv2/imgcodecs.hpp>

#include "testing/datasets.h"

namespace rise {
namespace {

namespace fs = std::filesystem;

class CalibrationTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("rise_calibration_test_" + std::to_string(std::random_device{}()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }

  fs::path Write(const std::string& name, const std::string& text) {
    const fs::path path = dir_ / name;
    std::ofstream(path) << text;
    return path;
  }

  fs::path dir_;
};

// What OpenCV's calibration sample (and cv::FileStorage << Mat) writes.
std::string Yaml(const std::string& k, const std::string& d, const std::string& extra = "") {
  return "%YAML:1.0\n---\n" + extra +
         "camera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ " + k +
         " ]\ndistortion_coefficients: !!opencv-matrix\n   rows: 1\n   cols: " +
         std::to_string(std::count(d.begin(), d.end(), ',') + 1) + "\n   dt: d\n   data: [ " + d + " ]\n";
}

const char kGoodK[] = "520.5, 0., 319.25, 0., 518.0, 241.5, 0., 0., 1.";

TEST_F(CalibrationTest, ReadsOpenCvYamlWithFiveCoefficientsAndImageSize) {
  const fs::path path =
      Write("c.yaml", Yaml(kGoodK, "-0.28, 0.07, 0.001, -0.002, 0.01", "image_width: 640\nimage_height: 480\n"));
  const Result<CameraCalibration> c = ReadCalibration(path);
  ASSERT_TRUE(c.ok()) << c.status().message();
  PinholeIntrinsics expected;
  expected << 520.5, 518.0, 319.25, 241.5, -0.28, 0.07, 0.001, -0.002, 0.01;
  EXPECT_EQ(c->intrinsics, expected);
  EXPECT_EQ(c->image_width, 640);
  EXPECT_EQ(c->image_height, 480);
}

TEST_F(CalibrationTest, FourCoefficientsMeanK3IsZeroAndSizeIsOptional) {
  const Result<CameraCalibration> c = ReadCalibration(Write("c.yml", Yaml(kGoodK, "-0.1, 0.02, 0.0, 0.0")));
  ASSERT_TRUE(c.ok()) << c.status().message();
  EXPECT_EQ(c->intrinsics[4], -0.1);
  EXPECT_EQ(c->intrinsics[8], 0.0);
  EXPECT_EQ(c->image_width, 0);
  EXPECT_EQ(c->image_height, 0);
}

TEST_F(CalibrationTest, EightCoefficientsAreAcceptedWhenTheRationalOnesAreZero) {
  const Result<CameraCalibration> c = ReadCalibration(Write("c.yaml", Yaml(kGoodK, "-0.1, 0.02, 0, 0, 0.003, 0, 0, 0")));
  ASSERT_TRUE(c.ok()) << c.status().message();
  EXPECT_EQ(c->intrinsics[8], 0.003);
}

TEST_F(CalibrationTest, NonZeroCoefficientsPastK3AreAClearError) {
  const fs::path path = Write("c.yaml", Yaml(kGoodK, "-0.1, 0.02, 0, 0, 0.003, 0.5, 0, 0"));
  const Result<CameraCalibration> c = ReadCalibration(path);
  ASSERT_FALSE(c.ok());
  EXPECT_NE(c.status().message().find(path.string()), std::string::npos) << c.status().message();
  EXPECT_NE(c.status().message().find("distortion_coefficients"), std::string::npos) << c.status().message();
  EXPECT_NE(c.status().message().find("entry 5"), std::string::npos) << c.status().message();
}

TEST_F(CalibrationTest, ReadsXmlAndPlainSequences) {
  const fs::path xml = Write("c.xml",
                             "<?xml version=\"1.0\"?>\n<opencv_storage>\n"
                             "<image_width>1280</image_width>\n<image_height>720</image_height>\n"
                             "<camera_matrix type_id=\"opencv-matrix\"><rows>3</rows><cols>3</cols><dt>d</dt>\n"
                             "  <data>900. 0. 640. 0. 905. 360. 0. 0. 1.</data></camera_matrix>\n"
                             "<distortion_coefficients type_id=\"opencv-matrix\"><rows>5</rows><cols>1</cols><dt>d</dt>\n"
                             "  <data>0.1 -0.2 0.0 0.0 0.05</data></distortion_coefficients>\n"
                             "</opencv_storage>\n");
  Result<CameraCalibration> c = ReadCalibration(xml);
  ASSERT_TRUE(c.ok()) << c.status().message();
  EXPECT_EQ(c->intrinsics[0], 900.0);
  EXPECT_EQ(c->intrinsics[1], 905.0);
  EXPECT_EQ(c->intrinsics[8], 0.05);
  EXPECT_EQ(c->image_width, 1280);

  c = ReadCalibration(Write("s.yaml",
                            "%YAML:1.0\ncamera_matrix: [500, 0, 320, 0, 500, 240, 0, 0, 1]\n"
                            "distortion_coefficients: [0.01, 0, 0, 0]\n"));
  ASSERT_TRUE(c.ok()) << c.status().message();
  EXPECT_EQ(c->intrinsics[2], 320.0);
  EXPECT_EQ(c->intrinsics[4], 0.01);
}

// Each bad file yields an error naming the file and what was wrong.
TEST_F(CalibrationTest, BadFilesNameTheFileAndTheNode) {
  struct Case {
    const char* name;
    std::string text;
    const char* expected;
  };
  const Case cases[] = {
      {"no_k.yaml", "%YAML:1.0\ndistortion_coefficients: [0, 0, 0, 0]\n", "missing node 'camera_matrix'"},
      {"no_d.yaml", "%YAML:1.0\ncamera_matrix: [500, 0, 320, 0, 500, 240, 0, 0, 1]\n",
       "missing node 'distortion_coefficients'"},
      {"k_size.yaml", "%YAML:1.0\ncamera_matrix: [500, 0, 320, 0, 500, 240]\ndistortion_coefficients: [0, 0, 0, 0]\n",
       "9 entries), found 6"},
      {"k_rows.yaml", Yaml("500, 0, 320, 0, 500, 240", "0, 0, 0, 0"), "'camera_matrix': expected a 3x3 matrix, found a matrix node OpenCV cannot read"},
      {"k_form.yaml", Yaml("500, 0, 320, 0, -500, 240, 0, 0, 1", "0, 0, 0, 0"), "fx, fy > 0"},
      {"skew.yaml", Yaml("500, 2, 320, 0, 500, 240, 0, 0, 1", "0, 0, 0, 0"), "skew"},
      // dt: u reads fx = 520 as 255 (OpenCV saturates): refused, not used.
      {"dt_u.yaml",
       "%YAML:1.0\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: u\n   data: [ 520, 0, 100, 0, 520, 90, "
       "0, 0, 1 ]\ndistortion_coefficients: [0, 0, 0, 0]\n",
       "dt u (8-bit unsigned)"},
      {"d_size.yaml", Yaml(kGoodK, "0.1, 0.2, 0.3"), "at least 4 entries"},
      {"d_string.yaml", "%YAML:1.0\ncamera_matrix: [500, 0, 320, 0, 500, 240, 0, 0, 1]\ndistortion_coefficients: none\n",
       "'distortion_coefficients': expected 4 or 5 numbers, found a string"},
      {"width.yaml", Yaml(kGoodK, "0, 0, 0, 0", "image_width: -3\nimage_height: 480\n"), "'image_width'"},
      {"half_size.yaml", Yaml(kGoodK, "0, 0, 0, 0", "image_width: 640\n"), "'image_height' is missing"},
      {"malformed.yaml", "%YAML:1.0\ncamera_matrix: [500, 0, 320\n  distortion: {{{\n", "malformed"},
      {"malformed.xml", "<?xml version=\"1.0\"?>\n<opencv_storage>\n<camera_matrix><rows>3</rows>\n", "malformed"},
  };
  for (const Case& c : cases) {
    const fs::path path = Write(c.name, c.text);
    const Result<CameraCalibration> r = ReadCalibration(path);
    ASSERT_FALSE(r.ok()) << c.name;
    EXPECT_NE(r.status().message().find(path.string()), std::string::npos) << c.name << ": " << r.status().message();
    EXPECT_NE(r.status().message().find(c.expected), std::string::npos) << c.name << ": " << r.status().message();
  }
  const Result<CameraCalibration> missing = ReadCalibration(dir_ / "absent.yaml");
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.status().code(), Status::Code::kIoError);
  EXPECT_NE(missing.status().message().find("absent.yaml: cannot read calibration: no such file"), std::string::npos)
      << missing.status().message();
}

// OpenCV 4.6's XML reader dereferences null on a NUL byte in the declaration
// (found by tests/fuzz; tests/fuzz/crashers/calibration): such a file is not
// text and is refused before OpenCV sees it. An empty file is named as such.
TEST_F(CalibrationTest, NulBytesAndEmptyFilesAreRefusedBeforeOpenCvParses) {
  const std::string crasher("<?xml version=\0\0\0\0\0\0\0\0Y\n", 24);
  const Result<CameraCalibration> nul = ReadCalibration(Write("nul.xml", crasher));
  ASSERT_FALSE(nul.ok());
  EXPECT_NE(nul.status().message().find("byte 14 is NUL: not a text file"), std::string::npos) << nul.status().message();
  const Result<CameraCalibration> empty = ReadCalibration(Write("empty.yaml", ""));
  ASSERT_FALSE(empty.ok());
  EXPECT_NE(empty.status().message().find("empty.yaml: empty file"), std::string::npos) << empty.status().message();
}

// A principal point outside the image is accepted but named: against the
// calibration's own size when it has one, else the images'.
TEST(CalibrationWarningsTest, PrincipalPointOutsideTheImageIsNamed) {
  CameraCalibration c = GuessIntrinsics(640, 480);
  EXPECT_TRUE(CalibrationWarnings(c, 640, 480).empty());
  c.intrinsics[2] = 5000.0;
  const std::vector<std::string> w = CalibrationWarnings(c, 640, 480);
  ASSERT_EQ(w.size(), 1u);
  EXPECT_NE(w[0].find("principal point (5000, 239.5) lies outside the 640 x 480 image"), std::string::npos) << w[0];
  c.intrinsics[2] = 319.5;
  c.intrinsics[3] = -1.0;
  EXPECT_EQ(CalibrationWarnings(c, 640, 480).size(), 1u);
  // Without a size of its own, the image decides.
  c.image_width = c.image_height = 0;
  c.intrinsics[3] = 700.0;
  EXPECT_TRUE(CalibrationWarnings(c, 1280, 960).empty());
  EXPECT_EQ(CalibrationWarnings(c, 640, 480).size(), 1u);
}

TEST(CalibrationGuessTest, GuessIsColmapsDefault) {
  const CameraCalibration c = GuessIntrinsics(640, 480);
  PinholeIntrinsics expected;
  expected << 768.0, 768.0, 319.5, 239.5, 0, 0, 0, 0, 0;
  EXPECT_EQ(c.intrinsics, expected);
  EXPECT_EQ(c.image_width, 640);
  EXPECT_EQ(c.image_height, 480);
  EXPECT_EQ(GuessIntrinsics(480, 1000).intrinsics[0], 1200.0);
}

// A JPEG whose APP1 segment holds the given EXIF entries (built with
// libexif, spliced after the SOI of an OpenCV-encoded image).
void WriteJpegWithExif(const fs::path& path, int width, int height, const std::vector<std::pair<ExifTag, double>>& tags) {
  ExifData* data = exif_data_new();
  exif_data_set_byte_order(data, EXIF_BYTE_ORDER_INTEL);
  const ExifByteOrder order = exif_data_get_byte_order(data);
  for (const auto& [tag, value] : tags) {
    ExifEntry* e = exif_entry_new();
    exif_content_add_entry(data->ifd[EXIF_IFD_EXIF], e);
    exif_entry_initialize(e, tag);
    if (e->format == EXIF_FORMAT_SHORT) {
      exif_set_short(e->data, order, static_cast<ExifShort>(value));
    } else if (e->format == EXIF_FORMAT_LONG) {
      exif_set_long(e->data, order, static_cast<ExifLong>(value));
    } else {
      // exif_entry_initialize leaves RATIONAL tags without storage.
      if (e->data == nullptr) {
        e->components = 1;
        e->format = EXIF_FORMAT_RATIONAL;
        e->size = exif_format_get_size(EXIF_FORMAT_RATIONAL);
        e->data = static_cast<unsigned char*>(malloc(e->size));
      }
      exif_set_rational(e->data, order, ExifRational{static_cast<ExifLong>(value * 1000.0), 1000});
    }
    exif_entry_unref(e);
  }
  unsigned char* app1 = nullptr;
  unsigned int app1_size = 0;
  exif_data_save_data(data, &app1, &app1_size);
  exif_data_unref(data);
  std::vector<uchar> jpeg;
  ASSERT_TRUE(cv::imencode(".jpg", cv::Mat(height, width, CV_8UC3, cv::Scalar(40, 80, 120)), jpeg));
  std::ofstream out(path, std::ios::binary);
  const unsigned char header[] = {0xFF, 0xD8, 0xFF, 0xE1, static_cast<unsigned char>((app1_size + 2) >> 8),
                                  static_cast<unsigned char>((app1_size + 2) & 0xFF)};
  out.write(reinterpret_cast<const char*>(header), sizeof(header));
  out.write(reinterpret_cast<const char*>(app1), app1_size);
  out.write(reinterpret_cast<const char*>(jpeg.data() + 2), static_cast<std::streamsize>(jpeg.size() - 2));
  free(app1);
}

TEST_F(CalibrationTest, ExifFocalLengthFromThe35mmEquivalent) {
  // The 43.27 mm diagonal over the image's 1280 pixels.
  const fs::path a = dir_ / "a.jpg";
  WriteJpegWithExif(a, 1024, 768, {{EXIF_TAG_FOCAL_LENGTH_IN_35MM_FILM, 35.0}, {EXIF_TAG_FOCAL_LENGTH, 4.3}});
  EXPECT_NEAR(ExifFocalLengthPx(a, 1024, 768), 35.0 * 1280.0 / std::hypot(36.0, 24.0), 1e-9);
  // FocalLength and a focal-plane resolution alone are not trusted: a
  // resized copy keeps the original's resolution.
  const fs::path b = dir_ / "b.jpg";
  WriteJpegWithExif(b, 640, 427,
                    {{EXIF_TAG_FOCAL_LENGTH, 18.0}, {EXIF_TAG_FOCAL_PLANE_X_RESOLUTION, 5315.4},
                     {EXIF_TAG_FOCAL_PLANE_RESOLUTION_UNIT, 2.0}, {EXIF_TAG_PIXEL_X_DIMENSION, 640.0}});
  EXPECT_EQ(ExifFocalLengthPx(b, 640, 427), 0.0);
  // No EXIF, or no file: 0, not an error.
  const fs::path png = dir_ / "plain.png";
  ASSERT_TRUE(cv::imwrite(png.string(), cv::Mat(48, 64, CV_8UC3, cv::Scalar(1, 2, 3))));
  EXPECT_EQ(ExifFocalLengthPx(png, 64, 48), 0.0);
  EXPECT_EQ(ExifFocalLengthPx(dir_ / "none.jpg", 64, 48), 0.0);
  EXPECT_EQ(GuessIntrinsics(1024, 768, 1035.0).intrinsics[0], 1035.0);
}

TEST(CalibrationExifTest, LundImagesGiveTheir35mmFocalLength) {
  RISE_REQUIRE_DATASET(image, "images/opensfm_lund/images/01.jpg");
  // EXIF: FocalLengthIn35mmFilm 35.
  EXPECT_NEAR(ExifFocalLengthPx(image, 1024, 768), 35.0 * 1280.0 / std::hypot(36.0, 24.0), 1e-9);
}

TEST(CalibrationScaleTest, DownscaledSizeRoundsAsCvResize) {
  int w = 0, h = 0;
  DownscaledSize(4000, 3000, 1000, &w, &h);
  EXPECT_EQ(w, 1000);
  EXPECT_EQ(h, 750);
  DownscaledSize(1001, 333, 500, &w, &h);
  EXPECT_EQ(w, 500);
  EXPECT_EQ(h, 166);  // 333 * 500 / 1001 = 166.33
  DownscaledSize(640, 480, 1000, &w, &h);
  EXPECT_EQ(w, 640);
  EXPECT_EQ(h, 480);
  DownscaledSize(640, 480, 0, &w, &h);
  EXPECT_EQ(w, 640);
}

TEST(CalibrationScaleTest, HalvingMapsPixelCentresAsCvResize) {
  CameraCalibration c = GuessIntrinsics(640, 480);
  c.intrinsics[4] = -0.2;
  const Result<CameraCalibration> half = ScaleCalibration(c, 320, 240);
  ASSERT_TRUE(half.ok()) << half.status().message();
  EXPECT_DOUBLE_EQ(half->intrinsics[0], 384.0);
  // The image centre stays the image centre: (320 - 1) / 2.
  EXPECT_DOUBLE_EQ(half->intrinsics[2], 159.5);
  EXPECT_DOUBLE_EQ(half->intrinsics[3], 119.5);
  EXPECT_EQ(half->intrinsics[4], -0.2);
  EXPECT_EQ(half->image_width, 320);
  // A source pixel x maps to s (x + 0.5) - 0.5: src pixel 1.5 (between 1 and 2) is dst pixel 0.5.
  PinholeIntrinsics k = c.intrinsics;
  k[2] = 1.5;
  c.intrinsics = k;
  EXPECT_DOUBLE_EQ(ScaleCalibration(c, 320, 240)->intrinsics[2], 0.5);

  CameraCalibration unknown;
  unknown.intrinsics = c.intrinsics;
  EXPECT_FALSE(ScaleCalibration(unknown, 320, 240).ok());
  EXPECT_FALSE(ScaleCalibration(c, 0, 240).ok());
}

}  // namespace
}  // namespace rise
