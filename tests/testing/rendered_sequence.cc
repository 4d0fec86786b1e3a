// SPDX-License-Identifier: BSD-3-Clause
#include "testing/rendered_sequence.h"

#include <utility>

namespace rise::testing {

SyntheticSequence* RenderedSequenceTest::sequence_ = nullptr;

void RenderedSequenceTest::RenderSequence(const SyntheticSequenceOptions& options) {
  Result<SyntheticSequence> s = RenderSyntheticSequence(options);
  ASSERT_TRUE(s.ok()) << s.status().message();
  sequence_ = new SyntheticSequence(std::move(s).value());
}

void RenderedSequenceTest::TearDownTestSuite() {
  delete sequence_;
  sequence_ = nullptr;
}

const Image& RenderedSequenceTest::View(int i) { return sequence_->images[i]; }

cv::Mat RenderedSequenceTest::ViewMat(int i) {
  Image& image = sequence_->images[i];
  return cv::Mat(image.height, image.width, CV_8UC3, image.data.data());
}

}  // namespace rise::testing
