// SPDX-License-Identifier: BSD-3-Clause
#include "rise/sfm/image.h"

#include <string>

namespace rise {

Image::Image(int w, int h, int c, uint8_t fill)
    : width(w < 0 ? 0 : w), height(h < 0 ? 0 : h), channels(c < 0 ? 0 : c) {
  data.assign(static_cast<size_t>(width) * height * channels, fill);
}

Status Image::Validate() const {
  if (width < 0 || height < 0) {
    return Status::InvalidArgument("image of " + std::to_string(width) + " x " + std::to_string(height) +
                                   " pixels: sizes must be >= 0");
  }
  if (!empty() && channels != 1 && channels != 3 && channels != 4) {
    return Status::InvalidArgument("image with " + std::to_string(channels) +
                                   " channels: expected 1 (grey), 3 (BGR) or 4 (BGRA)");
  }
  const size_t expected = empty() ? 0 : static_cast<size_t>(width) * height * channels;
  if (data.size() != expected) {
    return Status::InvalidArgument("image of " + std::to_string(width) + " x " + std::to_string(height) + " x " +
                                   std::to_string(channels) + ": " + std::to_string(data.size()) +
                                   " bytes of data, expected " + std::to_string(expected));
  }
  return Status::Ok();
}

}  // namespace rise
