// SPDX-License-Identifier: BSD-3-Clause
#include "sfm/opencv_views.h"

#include <cstring>
#include <string>

namespace rise::internal {

cv::Mat CvView(const Image& image) {
  if (image.empty() || image.data.empty()) return cv::Mat();
  // const_cast: cv::Mat has no const header; the callers only read.
  return cv::Mat(image.height, image.width, CV_8UC(image.channels), const_cast<uint8_t*>(image.data.data()));
}

cv::Mat CvView(const DescriptorMatrix& d) {
  if (d.empty()) return cv::Mat();
  return cv::Mat(d.rows(), d.cols(), d.type() == DescriptorMatrix::Type::kFloat32 ? CV_32F : CV_8U,
                 const_cast<void*>(d.data()));
}

Result<Image> ImageFromCv(const cv::Mat& mat) {
  if (mat.empty()) return Image();
  const int c = mat.channels();
  if (c != 1 && c != 3 && c != 4) {
    return Status::InvalidArgument("image with " + std::to_string(c) +
                                   " channels: expected 1 (grey), 3 (BGR) or 4 (BGRA)");
  }
  cv::Mat eight;
  if (mat.depth() == CV_8U) {
    eight = mat;
  } else {
    // The stretch DetectFeatures applied to 16-bit and float images before
    // Image existed, so that their features are unchanged.
    double lo = 0.0, hi = 0.0;
    cv::minMaxLoc(mat.reshape(1), &lo, &hi);
    const double scale = hi > lo ? 255.0 / (hi - lo) : 0.0;
    mat.convertTo(eight, CV_8U, scale, -lo * scale);
  }
  Image image(eight.cols, eight.rows, c);
  const size_t row_bytes = static_cast<size_t>(eight.cols) * c;
  for (int y = 0; y < eight.rows; ++y) std::memcpy(image.mutable_pixel(0, y), eight.ptr(y), row_bytes);
  return image;
}

DescriptorMatrix DescriptorsFromCv(const cv::Mat& mat) {
  if (mat.empty() || mat.channels() != 1 || (mat.depth() != CV_32F && mat.depth() != CV_8U)) return DescriptorMatrix();
  DescriptorMatrix d(mat.rows,
                     mat.cols,
                     mat.depth() == CV_32F ? DescriptorMatrix::Type::kFloat32 : DescriptorMatrix::Type::kUint8);
  for (int r = 0; r < mat.rows; ++r) {
    std::memcpy(static_cast<uint8_t*>(d.mutable_data()) + r * d.row_bytes(), mat.ptr(r), d.row_bytes());
  }
  return d;
}

}  // namespace rise::internal
