// SPDX-License-Identifier: BSD-3-Clause
// The sfm headers need no OpenCV: this test links rise::sfm alone, whose
// OpenCV dependency is private, so OpenCV's include path is not on its
// command line, and every public sfm header must still compile. Through
// them alone, an Image goes in and a reconstruction comes out.
#include <gtest/gtest.h>

#include "rise/sfm/calibration.h"
#include "rise/sfm/export.h"
#include "rise/sfm/features.h"
#include "rise/sfm/frame_source.h"
#include "rise/sfm/image.h"
#include "rise/sfm/incremental_sfm.h"
#include "rise/sfm/synthetic_sequence.h"
#include "rise/sfm/tracks.h"

#if __has_include(<opencv2/core.hpp>)
#error "OpenCV's headers are on this test's include path: rise::sfm leaks its OpenCV dependency"
#endif

namespace rise {
namespace {

TEST(PublicHeadersTest, ImagesInReportsOutWithoutOpenCv) {
  SfmOptions o;
  IncrementalSfm sfm(o);
  Image bad(64, 64, 3);
  bad.data.pop_back();
  const SfmViewReport a = sfm.AddView("short.png", bad);
  EXPECT_TRUE(a.skipped);
  EXPECT_NE(a.message.find("bytes"), std::string::npos) << a.message;
  const SfmViewReport b = sfm.AddView("blank.png", Image(64, 64, 1, 128));
  EXPECT_TRUE(b.skipped);
  EXPECT_EQ(b.view, 1);
  const SfmReconstruction rec = sfm.Reconstruction();
  EXPECT_EQ(rec.views.size(), 2u);
  // TracksPng needs a registered image's pixels: bad input is an error.
  EXPECT_FALSE(TracksPng(rec, Image(), 0).ok());
  EXPECT_FALSE(TracksPng(rec, Image(8, 8, 3), 5).ok());
  const Result<std::string> png = TracksPng(rec, Image(16, 16, 4, 9), 0);
  ASSERT_TRUE(png.ok()) << png.status().message();
  EXPECT_EQ(png->substr(1, 3), "PNG");
}

}  // namespace
}  // namespace rise
