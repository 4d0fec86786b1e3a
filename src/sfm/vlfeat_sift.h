// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_SRC_SFM_VLFEAT_SIFT_H_
#define RISE_SRC_SFM_VLFEAT_SIFT_H_

#include <vector>

#include <opencv2/core.hpp>

namespace rise::internal {

// SIFT as COLMAP extracts it on the CPU: VLFeat's detector and descriptor
// with COLMAP's defaults (first octave -1, 4 octaves of 3 levels, peak
// threshold 0.02 / 3, edge threshold 10, up to two orientations per
// location). The `max_locations` largest-scale locations are kept, each with
// all of its orientations. Descriptors are L2-normalized and scaled as
// OpenCV's (x 512, at most 255), so that thresholds tuned on OpenCV's SIFT
// carry over. The Gaussian pyramid is built with OpenCV's filters into
// VLFeat's own buffers: Debian's VLFeat has no SIMD code, and its
// convolutions took most of the time. `grey` is 8-bit, one channel; false
// when the filter's buffers cannot be allocated.
bool DetectSiftVlfeat(const cv::Mat& grey, int max_locations, std::vector<cv::KeyPoint>* keypoints,
                      cv::Mat* descriptors);

// Frees the filters kept for the next image (gigabytes for large images);
// FrameSource calls it when it goes away. Filters in use are not affected.
void ReleaseKeptSiftFilters();

}  // namespace rise::internal

#endif  // RISE_SRC_SFM_VLFEAT_SIFT_H_
