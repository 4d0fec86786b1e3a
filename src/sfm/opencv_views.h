// SPDX-License-Identifier: BSD-3-Clause
// rise's Image and DescriptorMatrix seen as cv::Mat, for the .cc files that
// hand them to OpenCV. The headers share the memory of what they view, so
// they must not outlive it; OpenCV never writes through them here.
#ifndef RISE_SRC_SFM_OPENCV_VIEWS_H_
#define RISE_SRC_SFM_OPENCV_VIEWS_H_

#include <opencv2/core.hpp>

#include "rise/core/status.h"
#include "rise/sfm/features.h"
#include "rise/sfm/image.h"

namespace rise::internal {

// A CV_8UC(channels) header over image.data (empty for an empty image).
cv::Mat CvView(const Image& image);
// A CV_32F or CV_8U header over the descriptors (empty when they are).
cv::Mat CvView(const DescriptorMatrix& descriptors);

// A copy of an 8-bit grey, BGR or BGRA matrix (any stride) as an Image;
// deeper samples are stretched from their min..max to 0..255 first, as
// ReadImage documents. InvalidArgument for other channel counts.
Result<Image> ImageFromCv(const cv::Mat& mat);
// A copy of a CV_32F or CV_8U single-channel matrix; an empty matrix for
// any other type (a detector returns no other).
DescriptorMatrix DescriptorsFromCv(const cv::Mat& mat);

}  // namespace rise::internal

#endif  // RISE_SRC_SFM_OPENCV_VIEWS_H_
