// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_SFM_IMAGE_H_
#define RISE_SFM_IMAGE_H_

#include <cstddef>
#include <cstdint>
#include <vector>

#include "rise/core/status.h"

namespace rise {

// An 8-bit image owned by rise, so that its users need no OpenCV headers.
// Rows top to bottom, pixels left to right, channels interleaved, no padding.
// Channel order is OpenCV's, since OpenCV decodes the files: 1 = grey,
// 3 = B, G, R, 4 = B, G, R, A. The library wraps it in a cv::Mat header
// without copying the pixels.
struct Image {
  int width = 0;
  int height = 0;
  int channels = 0;           // 1, 3 or 4.
  std::vector<uint8_t> data;  // height * width * channels bytes.

  Image() = default;
  // A width x height image of `channels` channels, every byte `fill`.
  Image(int width, int height, int channels, uint8_t fill = 0);

  bool empty() const { return width == 0 || height == 0; }
  // The first channel of pixel (x, y); no bounds check.
  const uint8_t* pixel(int x, int y) const { return data.data() + (static_cast<size_t>(y) * width + x) * channels; }
  uint8_t* mutable_pixel(int x, int y) { return data.data() + (static_cast<size_t>(y) * width + x) * channels; }
  // OK, or InvalidArgument naming what is wrong: negative size, channels not
  // 1, 3 or 4 (for a non-empty image), data.size() not width * height * channels.
  Status Validate() const;
};

}  // namespace rise

#endif  // RISE_SFM_IMAGE_H_
