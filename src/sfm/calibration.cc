// SPDX-License-Identifier: BSD-3-Clause
#include "rise/sfm/calibration.h"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <string>
#include <vector>

#include <libexif/exif-data.h>
#include <opencv2/core.hpp>

namespace rise {
namespace {

std::string Describe(const std::vector<double>& v) {
  std::ostringstream s;
  s.precision(17);
  s << "[";
  for (size_t i = 0; i < v.size(); ++i) s << (i ? ", " : "") << v[i];
  s << "]";
  return s.str();
}

// A matrix node (`!!opencv-matrix` / `type_id="opencv-matrix"`) or a plain
// sequence of numbers, flattened row by row. Returns false (with *why) if it
// is neither or holds something that is not a number.
bool ReadNumbers(const cv::FileNode& node, std::vector<double>* out, std::string* why) {
  out->clear();
  if (node.isMap()) {
    cv::Mat m;
    try {
      node >> m;
    } catch (const cv::Exception& e) {
      *why = "a matrix node OpenCV cannot read (" + e.err + ")";
      return false;
    }
    if (m.empty()) {
      *why = "a matrix node without data";
      return false;
    }
    if (m.channels() != 1) {
      *why = "a matrix with " + std::to_string(m.channels()) + " channels";
      return false;
    }
    // OpenCV clamps each entry to an 8- or 16-bit type's range while reading
    // (dt: u turns fx = 520 into 255), so such a matrix cannot be trusted.
    if (m.depth() == CV_8U || m.depth() == CV_8S || m.depth() == CV_16U || m.depth() == CV_16S) {
      static const char* const kNames[] = {"u (8-bit unsigned)", "c (8-bit signed)", "w (16-bit unsigned)",
                                           "s (16-bit signed)"};
      *why = std::string("a matrix of dt ") + kNames[m.depth()] +
             ", whose entries OpenCV clamps to that type's range while reading (store it as dt: d)";
      return false;
    }
    m.convertTo(m, CV_64F);
    for (int r = 0; r < m.rows; ++r) {
      for (int c = 0; c < m.cols; ++c) out->push_back(m.at<double>(r, c));
    }
    return true;
  }
  if (node.isSeq()) {
    for (cv::FileNodeIterator it = node.begin(); it != node.end(); ++it) {
      const cv::FileNode item = *it;
      if (!item.isReal() && !item.isInt()) {
        *why = "a sequence with a non-numeric entry";
        return false;
      }
      out->push_back(static_cast<double>(item));
    }
    return true;
  }
  *why = node.isString() ? "a string" : "a scalar";
  return false;
}

Result<int> ReadSize(const std::string& file, const cv::FileNode& node, const char* name) {
  if (node.empty()) return 0;
  if (!node.isInt() || static_cast<int>(node) <= 0) {
    return Status::ParseError(file + ": node '" + name + "': expected a positive integer");
  }
  return static_cast<int>(node);
}

Result<CameraCalibration> ReadOpened(const std::string& file, const cv::FileStorage& fs) {
  CameraCalibration calibration;
  std::vector<double> k, d;
  std::string why;
  const cv::FileNode k_node = fs["camera_matrix"];
  if (k_node.empty()) return Status::ParseError(file + ": missing node 'camera_matrix' (expected a 3x3 matrix)");
  if (!ReadNumbers(k_node, &k, &why)) {
    return Status::ParseError(file + ": node 'camera_matrix': expected a 3x3 matrix, found " + why);
  }
  if (k.size() != 9) {
    return Status::ParseError(file + ": node 'camera_matrix': expected a 3x3 matrix (9 entries), found " +
                              std::to_string(k.size()) + " entries");
  }
  if (!std::all_of(k.begin(), k.end(), [](double x) { return std::isfinite(x); }) || !(k[0] > 0.0) || !(k[4] > 0.0) ||
      k[3] != 0.0 || k[6] != 0.0 || k[7] != 0.0 || k[8] != 1.0) {
    return Status::ParseError(file + ": node 'camera_matrix': expected [fx 0 cx; 0 fy cy; 0 0 1] with fx, fy > 0, found " +
                              Describe(k));
  }
  // rise's model has no skew; a calibration with one would be silently wrong.
  if (std::abs(k[1]) > 1e-9 * k[0]) {
    return Status::ParseError(file + ": node 'camera_matrix': skew " + std::to_string(k[1]) +
                              " is not supported (rise's pinhole model has none)");
  }
  const cv::FileNode d_node = fs["distortion_coefficients"];
  if (d_node.empty()) {
    return Status::ParseError(file + ": missing node 'distortion_coefficients' (expected k1 k2 p1 p2 [k3])");
  }
  if (!ReadNumbers(d_node, &d, &why)) {
    return Status::ParseError(file + ": node 'distortion_coefficients': expected 4 or 5 numbers, found " + why);
  }
  if (d.size() < 4) {
    return Status::ParseError(file + ": node 'distortion_coefficients': expected at least 4 entries (k1 k2 p1 p2), found " +
                              std::to_string(d.size()));
  }
  if (!std::all_of(d.begin(), d.end(), [](double x) { return std::isfinite(x); })) {
    return Status::ParseError(file + ": node 'distortion_coefficients': non-finite entry in " + Describe(d));
  }
  for (size_t i = 5; i < d.size(); ++i) {
    if (d[i] != 0.0) {
      return Status::ParseError(file + ": node 'distortion_coefficients': entry " + std::to_string(i) + " = " +
                                std::to_string(d[i]) +
                                " is not zero; rise's model has 5 coefficients (k1 k2 p1 p2 k3), not the rational or "
                                "thin-prism ones");
    }
  }
  calibration.intrinsics << k[0], k[4], k[2], k[5], d[0], d[1], d[2], d[3], d.size() > 4 ? d[4] : 0.0;
  Result<int> width = ReadSize(file, fs["image_width"], "image_width");
  if (!width.ok()) return width.status();
  Result<int> height = ReadSize(file, fs["image_height"], "image_height");
  if (!height.ok()) return height.status();
  if ((*width == 0) != (*height == 0)) {
    return Status::ParseError(file + ": node '" + std::string(*width == 0 ? "image_width" : "image_height") +
                              "' is missing while its partner is given");
  }
  calibration.image_width = *width;
  calibration.image_height = *height;
  return calibration;
}

}  // namespace

Result<CameraCalibration> ReadCalibration(const std::filesystem::path& path) {
  const std::string file = path.string();
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) {
    return Status::IoError(file + ": cannot read calibration: not a regular file");
  }
  try {
    cv::FileStorage fs(file, cv::FileStorage::READ);
    if (!fs.isOpened()) return Status::IoError(file + ": cannot open as an OpenCV FileStorage (YAML or XML) file");
    return ReadOpened(file, fs);
  } catch (const cv::Exception& e) {
    // FileStorage throws on malformed YAML/XML; e.what() names OpenCV's own source line, err its reason.
    return Status::ParseError(file + ": malformed OpenCV FileStorage file: " + e.err);
  }
}

CameraCalibration GuessIntrinsics(int width, int height) { return GuessIntrinsics(width, height, 1.2 * std::max(width, height)); }

CameraCalibration GuessIntrinsics(int width, int height, double focal_px) {
  RISE_CHECK(width > 0 && height > 0 && focal_px > 0.0)
      << "GuessIntrinsics(" << width << ", " << height << ", " << focal_px << ")";
  CameraCalibration c;
  c.intrinsics << focal_px, focal_px, 0.5 * (width - 1), 0.5 * (height - 1), 0, 0, 0, 0, 0;
  c.image_width = width;
  c.image_height = height;
  return c;
}

namespace {

// One EXIF-IFD value as a double (SHORT, LONG or RATIONAL); 0 if absent.
double ExifNumber(ExifData* data, ExifTag tag) {
  ExifEntry* e = exif_content_get_entry(data->ifd[EXIF_IFD_EXIF], tag);
  if (e == nullptr || e->components < 1 || e->data == nullptr) return 0.0;
  const ExifByteOrder order = exif_data_get_byte_order(data);
  switch (e->format) {
    case EXIF_FORMAT_SHORT: return exif_get_short(e->data, order);
    case EXIF_FORMAT_LONG: return exif_get_long(e->data, order);
    case EXIF_FORMAT_RATIONAL: {
      const ExifRational r = exif_get_rational(e->data, order);
      return r.denominator != 0 ? static_cast<double>(r.numerator) / r.denominator : 0.0;
    }
    default: return 0.0;
  }
}

}  // namespace

double ExifFocalLengthPx(const std::filesystem::path& image, int width, int height) {
  if (width <= 0 || height <= 0) return 0.0;
  ExifData* data = exif_data_new_from_file(image.string().c_str());
  if (data == nullptr) return 0.0;
  // FocalLength over a sensor width from FocalPlaneXResolution is not used:
  // resized copies keep the original's resolution (balbianello's says a
  // 3 mm sensor, f = 3765 px, where Bundler has 519 px).
  const double f35 = ExifNumber(data, EXIF_TAG_FOCAL_LENGTH_IN_35MM_FILM);
  exif_data_unref(data);
  const double f = f35 * std::hypot(width, height) / std::hypot(36.0, 24.0);
  return std::isfinite(f) && f > 0.0 ? f : 0.0;
}

void DownscaledSize(int width, int height, int max_dim, int* new_width, int* new_height) {
  RISE_CHECK(width > 0 && height > 0) << "DownscaledSize(" << width << ", " << height << ")";
  *new_width = width;
  *new_height = height;
  const int largest = std::max(width, height);
  if (max_dim <= 0 || largest <= max_dim) return;
  const double s = static_cast<double>(max_dim) / largest;
  // cv::resize(src, dst, Size(), s, s) uses round(s * size); keep at least one pixel.
  *new_width = std::max(1, static_cast<int>(std::lround(s * width)));
  *new_height = std::max(1, static_cast<int>(std::lround(s * height)));
}

Result<CameraCalibration> ScaleCalibration(const CameraCalibration& calibration, int new_width, int new_height) {
  if (calibration.image_width <= 0 || calibration.image_height <= 0) {
    return Status::InvalidArgument("ScaleCalibration: the calibration's image size is unknown (image_width/image_height)");
  }
  if (new_width <= 0 || new_height <= 0) {
    return Status::InvalidArgument("ScaleCalibration: new size " + std::to_string(new_width) + "x" +
                                   std::to_string(new_height) + " must be positive");
  }
  const double sx = static_cast<double>(new_width) / calibration.image_width;
  const double sy = static_cast<double>(new_height) / calibration.image_height;
  CameraCalibration out = calibration;
  PinholeIntrinsics& k = out.intrinsics;
  k[0] *= sx;
  k[1] *= sy;
  // cv::resize samples dst pixel x at src (x + 0.5) / s - 0.5: pixel centres, not corners, scale.
  k[2] = sx * (k[2] + 0.5) - 0.5;
  k[3] = sy * (k[3] + 0.5) - 0.5;
  out.image_width = new_width;
  out.image_height = new_height;
  return out;
}

}  // namespace rise
