// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_TESTS_TESTING_RENDERED_SEQUENCE_H_
#define RISE_TESTS_TESTING_RENDERED_SEQUENCE_H_

#include <gtest/gtest.h>
#include <opencv2/core.hpp>

#include "rise/sfm/image.h"
#include "rise/sfm/synthetic_sequence.h"

namespace rise::testing {

// A suite fixture over one rendered synthetic sequence. Rendering takes
// seconds, so a suite renders once, in its SetUpTestSuite:
//
//   static void SetUpTestSuite() { RenderSequence(options); }
//
// and its tests share the views. gtest runs one suite at a time and
// TearDownTestSuite frees the sequence, so suites of one binary can share
// sequence_ and still each see their own.
class RenderedSequenceTest : public ::testing::Test {
 protected:
  // On failure the suite's tests see a null sequence_ (and the failure).
  static void RenderSequence(const SyntheticSequenceOptions& options);
  static void TearDownTestSuite();
  // View i as the library takes it.
  static const Image& View(int i);
  // View i as a cv::Mat over the sequence's own bytes, without a copy, for
  // checks against OpenCV itself.
  static cv::Mat ViewMat(int i);

  static SyntheticSequence* sequence_;
};

}  // namespace rise::testing

#endif  // RISE_TESTS_TESTING_RENDERED_SEQUENCE_H_
