// SPDX-License-Identifier: BSD-3-Clause
// SIFT as COLMAP extracts it: rise builds VLFeat's Gaussian pyramid with
// OpenCV's filters, so its keypoints and descriptors are checked against
// VLFeat's own pipeline on a rendered view; filters kept for the next image
// give what fresh ones give; and the cap keeps the coarsest locations with
// all of their orientations.
#include "sfm/vlfeat_sift.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <map>
#include <set>
#include <tuple>
#include <utility>
#include <vector>

#include <gtest/gtest.h>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "rise/sfm/synthetic_sequence.h"

#include "testing/rendered_sequence.h"

extern "C" {
#include <vl/sift.h>
}

namespace rise {
namespace {

constexpr int kAll = std::numeric_limits<int>::max();

struct Feature {
  float x, y, sigma;
  std::array<float, 128> descriptor;
};

// VLFeat run as COLMAP runs it (vl_sift_process_first_octave and
// vl_sift_process_next_octave), descriptors scaled as rise scales them.
std::vector<Feature> VlfeatReference(const cv::Mat& grey) {
  cv::Mat image;
  grey.convertTo(image, CV_32F, 1.0 / 255.0);
  VlSiftFilt* f = vl_sift_new(image.cols, image.rows, 4, 3, -1);
  vl_sift_set_peak_thresh(f, 0.02 / 3.0);
  vl_sift_set_edge_thresh(f, 10.0);
  std::vector<Feature> out;
  for (int err = vl_sift_process_first_octave(f, image.ptr<float>()); err == VL_ERR_OK;
       err = vl_sift_process_next_octave(f)) {
    vl_sift_detect(f);
    const VlSiftKeypoint* keys = vl_sift_get_keypoints(f);
    for (int i = 0; i < vl_sift_get_nkeypoints(f); ++i) {
      double angles[4];
      const int n = std::min(2, vl_sift_calc_keypoint_orientations(f, angles, &keys[i]));
      for (int a = 0; a < n; ++a) {
        Feature feature{keys[i].x, keys[i].y, keys[i].sigma, {}};
        vl_sift_calc_keypoint_descriptor(f, feature.descriptor.data(), &keys[i], angles[a]);
        for (float& v : feature.descriptor) v = std::min(255.0f, 512.0f * v);
        out.push_back(feature);
      }
    }
  }
  vl_sift_delete(f);
  return out;
}

std::vector<Feature> Rise(const cv::Mat& grey, int max_locations, std::vector<cv::KeyPoint>* keypoints = nullptr) {
  std::vector<cv::KeyPoint> k;
  cv::Mat d;
  EXPECT_TRUE(internal::DetectSiftVlfeat(grey, max_locations, &k, &d));
  std::vector<Feature> out;
  for (size_t i = 0; i < k.size(); ++i) {
    Feature feature{k[i].pt.x, k[i].pt.y, 0.5f * k[i].size, {}};
    std::copy_n(d.ptr<float>(static_cast<int>(i)), 128, feature.descriptor.data());
    out.push_back(feature);
  }
  if (keypoints != nullptr) *keypoints = k;
  return out;
}

double Distance(const std::array<float, 128>& a, const std::array<float, 128>& b) {
  double s = 0.0;
  for (int c = 0; c < 128; ++c) s += (a[c] - b[c]) * (a[c] - b[c]);
  return std::sqrt(s);
}

// For each feature of `from`, the feature of `to` at the same place and
// scale with the nearest descriptor (a location may hold two orientations).
std::vector<double> MatchDistances(const std::vector<Feature>& from, const std::vector<Feature>& to) {
  std::vector<double> out;
  for (const Feature& a : from) {
    double best = std::numeric_limits<double>::infinity();
    for (const Feature& b : to) {
      if (std::abs(a.x - b.x) < 0.05 && std::abs(a.y - b.y) < 0.05 && std::abs(a.sigma - b.sigma) < 0.01 * a.sigma) {
        best = std::min(best, Distance(a.descriptor, b.descriptor));
      }
    }
    out.push_back(best);
  }
  return out;
}

class VlfeatSiftTest : public testing::RenderedSequenceTest {
 protected:
  static void SetUpTestSuite() {
    SyntheticSequenceOptions o;
    o.num_views = 1;
    RenderSequence(o);
  }
  static cv::Mat Grey() {
    cv::Mat grey;
    cv::cvtColor(ViewMat(0), grey, cv::COLOR_BGR2GRAY);
    return grey;
  }
};

// The same keypoints as VLFeat's own pyramid, and descriptors within 2% of
// a descriptor's norm (512): OpenCV's Gaussian is VLFeat's up to float
// rounding (all 3195 of this view agree; 1% is left for rounding elsewhere).
TEST_F(VlfeatSiftTest, MatchesVlfeatsOwnPyramid) {
  const cv::Mat grey = Grey();
  const std::vector<Feature> reference = VlfeatReference(grey);
  const std::vector<Feature> rise = Rise(grey, kAll);
  ASSERT_GT(reference.size(), 300u);
  for (const auto& [from, to, name] :
       {std::make_tuple(&reference, &rise, "VLFeat's in rise's"), std::make_tuple(&rise, &reference, "rise's in VLFeat's")}) {
    std::vector<double> d = MatchDistances(*from, *to);
    const size_t found = std::count_if(d.begin(), d.end(), [](double x) { return std::isfinite(x); });
    const size_t close = std::count_if(d.begin(), d.end(), [](double x) { return x < 0.02 * 512.0; });
    EXPECT_GE(found, 0.99 * d.size()) << name << ": " << found << " of " << d.size() << " found";
    EXPECT_GE(close, 0.99 * d.size()) << name << ": " << close << " of " << d.size() << " close";
  }
}

// A filter kept from the last image of the same size gives what a fresh one
// gives, with another image between them.
TEST_F(VlfeatSiftTest, KeptFiltersGiveWhatFreshOnesGive) {
  const cv::Mat grey = Grey();
  internal::ReleaseKeptSiftFilters();
  const std::vector<Feature> fresh = Rise(grey, kAll);
  cv::Mat other;
  cv::flip(grey, other, 1);
  Rise(other, kAll);
  const std::vector<Feature> kept = Rise(grey, kAll);
  ASSERT_EQ(kept.size(), fresh.size());
  for (size_t i = 0; i < kept.size(); ++i) {
    EXPECT_EQ(kept[i].x, fresh[i].x);
    EXPECT_EQ(kept[i].y, fresh[i].y);
    EXPECT_EQ(Distance(kept[i].descriptor, fresh[i].descriptor), 0.0) << i;
  }
  internal::ReleaseKeptSiftFilters();
}

// The cap counts locations and keeps the coarsest: octaves 0-2 first, by
// scale, then octave -1's largest scales while room is left; a kept
// location keeps all of its orientations, at most two.
TEST_F(VlfeatSiftTest, CapKeepsTheCoarsestLocationsWithAllTheirOrientations) {
  const cv::Mat grey = Grey();
  std::vector<cv::KeyPoint> all_k, kept_k;
  const std::vector<Feature> all = Rise(grey, kAll, &all_k);
  using Location = std::pair<float, float>;
  std::map<Location, std::vector<size_t>> all_at;
  for (size_t i = 0; i < all_k.size(); ++i) all_at[{all_k[i].pt.x, all_k[i].pt.y}].push_back(i);
  for (const auto& [at, rows] : all_at) EXPECT_LE(rows.size(), 2u);
  int coarse = 0;
  for (const auto& [at, rows] : all_at) coarse += all_k[rows[0]].octave >= 0 ? 1 : 0;
  ASSERT_GT(coarse, 20);
  ASSERT_GT(static_cast<int>(all_at.size()) - coarse, 100);
  // A cap inside octave -1's share, and one inside the coarse octaves'.
  for (const int cap : {coarse + 100, coarse / 2}) {
    const std::vector<Feature> kept = Rise(grey, cap, &kept_k);
    std::map<Location, std::vector<size_t>> kept_at;
    for (size_t i = 0; i < kept_k.size(); ++i) kept_at[{kept_k[i].pt.x, kept_k[i].pt.y}].push_back(i);
    EXPECT_EQ(static_cast<int>(kept_at.size()), cap);
    double smallest_kept = std::numeric_limits<double>::infinity();
    for (const auto& [at, rows] : kept_at) {
      ASSERT_EQ(all_at.count(at), 1u) << "not one of the uncapped locations";
      const std::vector<size_t>& same = all_at[at];
      ASSERT_EQ(rows.size(), same.size()) << "a kept location keeps all of its orientations";
      for (size_t r = 0; r < rows.size(); ++r) {
        EXPECT_EQ(Distance(kept[rows[r]].descriptor, all[same[r]].descriptor), 0.0);
      }
      const bool fine = kept_k[rows[0]].octave < 0;
      if (cap <= coarse) {
        EXPECT_FALSE(fine) << "octave -1 is kept only when the coarse octaves leave room";
      }
      if (fine == (cap > coarse)) smallest_kept = std::min<double>(smallest_kept, kept_k[rows[0]].size);
    }
    for (const auto& [at, rows] : all_at) {
      if (kept_at.count(at) != 0) continue;
      const cv::KeyPoint& k = all_k[rows[0]];
      if (cap > coarse) {
        EXPECT_LT(k.octave, 0) << "every coarse location is kept before octave -1's";
        EXPECT_LE(k.size, smallest_kept);
      } else if (k.octave >= 0) {
        EXPECT_LE(k.size, smallest_kept);
      }
    }
  }
}

}  // namespace
}  // namespace rise
