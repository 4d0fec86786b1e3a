// SPDX-License-Identifier: BSD-3-Clause
#include "sfm/vlfeat_sift.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <memory>
#include <mutex>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

extern "C" {
#include <vl/sift.h>
}

namespace rise::internal {
namespace {

// COLMAP's SiftExtractionOptions defaults.
constexpr int kNumOctaves = 4;
constexpr int kOctaveResolution = 3;
constexpr int kFirstOctave = -1;
constexpr double kPeakThreshold = 0.02 / kOctaveResolution;
constexpr double kEdgeThreshold = 10.0;
constexpr int kMaxOrientations = 2;
// Octaves smaller than this are not searched (VLFeat would; they hold no
// keypoint away from the border, and the filters need the room).
constexpr int kMinOctaveSide = 8;

using SiftPtr = std::unique_ptr<VlSiftFilt, void (*)(VlSiftFilt*)>;

float* Level(VlSiftFilt* f, int s) {
  return f->octave + static_cast<size_t>(f->octave_width) * f->octave_height * (s - f->s_min);
}

// The smoothing VLFeat's pyramid applies between levels: a Gaussian of
// half-width max(ceil(4 sigma), 1), borders continued. In place when in == out.
void Smooth(const float* in, float* out, int w, int h, double sigma) {
  const int half = std::max(1, static_cast<int>(std::ceil(4.0 * sigma)));
  const cv::Mat src(h, w, CV_32F, const_cast<float*>(in));
  cv::Mat dst(h, w, CV_32F, out);
  cv::GaussianBlur(src, dst, cv::Size(2 * half + 1, 2 * half + 1), sigma, sigma, cv::BORDER_REPLICATE);
}

// VLFeat's doubling: out(2x) = in(x), out(2x + 1) = (in(x) + in(x + 1)) / 2,
// the last sample repeated, in both directions (so out's pixel 2x is in's x).
void Upsample(const cv::Mat& in, float* out) {
  const int w = in.cols, h = in.rows, ow = 2 * w;
  // The even rows first, doubled along x; then each odd row between them.
  for (int y = 0; y < h; ++y) {
    const float* a = in.ptr<float>(y);
    float* r = out + static_cast<size_t>(2 * y) * ow;
    for (int x = 0; x + 1 < w; ++x) {
      r[2 * x] = a[x];
      r[2 * x + 1] = 0.5f * (a[x] + a[x + 1]);
    }
    r[ow - 2] = r[ow - 1] = a[w - 1];
  }
  for (int y = 0; y < h; ++y) {
    const float* a = out + static_cast<size_t>(2 * y) * ow;
    const float* b = y + 1 < h ? a + 2 * ow : a;
    float* odd = out + static_cast<size_t>(2 * y + 1) * ow;
    for (int x = 0; x < ow; ++x) odd[x] = y + 1 < h ? 0.5f * (a[x] + b[x]) : a[x];
  }
}

// Levels s_min + 1 .. s_max of the octave whose level s_min is in place.
void FillOctave(VlSiftFilt* f, int o, int w, int h) {
  for (int s = f->s_min + 1; s <= f->s_max; ++s) {
    Smooth(Level(f, s - 1), Level(f, s), w, h, f->dsigma0 * std::pow(f->sigmak, s));
  }
  f->o_cur = o;
  f->nkeys = 0;
  f->grad_o = o - 1;  // VLFeat's gradient cache is for another octave.
}

// Octave -1 from the image (vl_sift_process_first_octave, OpenCV's filters).
void FirstOctave(VlSiftFilt* f, const cv::Mat& image) {
  const int o = f->o_min;  // -1
  const int w = f->width * 2, h = f->height * 2;
  f->octave_width = w;
  f->octave_height = h;
  Upsample(image, Level(f, f->s_min));
  // The image is taken as smoothed by sigman at its own resolution.
  const double sa = f->sigma0 * std::pow(f->sigmak, f->s_min);
  const double sb = f->sigman * std::pow(2.0, -o);
  if (sa > sb) Smooth(Level(f, f->s_min), Level(f, f->s_min), w, h, std::sqrt(sa * sa - sb * sb));
  FillOctave(f, o, w, h);
}

// Octave o of `to` from the octave before it in `from` (which may be `to`):
// every other sample of level s_min + S, which has twice the smoothing of
// level s_min (vl_sift_process_next_octave). False when too small to search.
bool NextOctave(VlSiftFilt* from, VlSiftFilt* to, int o) {
  const int pw = from->octave_width, ph = from->octave_height;
  const int w = pw / 2, h = ph / 2;
  if (w < kMinOctaveSide || h < kMinOctaveSide) return false;
  const int s_best = std::min(from->s_min + from->S, from->s_max);
  const float* src = Level(from, s_best);
  to->octave_width = w;
  to->octave_height = h;
  // Also when from == to: the new level s_min (a quarter of the old level's
  // size, at the buffer's start) ends before the old level s_best begins.
  float* dst = Level(to, to->s_min);
  for (int y = 0; y < h; ++y) {
    const float* row = src + static_cast<size_t>(2 * y) * pw;
    float* r = dst + static_cast<size_t>(y) * w;
    for (int x = 0; x < w; ++x) r[x] = row[2 * x];
  }
  const double sa = to->sigma0 * std::pow(to->sigmak, to->s_min);
  const double sb = to->sigma0 * std::pow(to->sigmak, s_best - to->S);
  if (sa > sb) Smooth(Level(to, to->s_min), Level(to, to->s_min), w, h, std::sqrt(sa * sa - sb * sb));
  FillOctave(to, o, w, h);
  return true;
}

// Filters are kept for the next image: a sequence's images share a size,
// and touching the buffers' fresh pages (about 360 bytes per pixel of the
// image, most of it octave -1's) cost more than the pyramid itself on
// 8-megapixel images. At most kKeptFilters are kept: the two of the one
// image a FrameSource detects at a time.
constexpr size_t kKeptFilters = 2;
std::mutex filters_mutex;
std::vector<SiftPtr>& KeptFilters() {
  static std::vector<SiftPtr>* kept = new std::vector<SiftPtr>();  // never destroyed: no order problem at exit.
  return *kept;
}

SiftPtr TakeFilter(int w, int h, int octaves, int first_octave) {
  {
    std::lock_guard<std::mutex> lock(filters_mutex);
    std::vector<SiftPtr>& kept = KeptFilters();
    for (size_t i = 0; i < kept.size(); ++i) {
      const VlSiftFilt* k = kept[i].get();
      if (k->width == w && k->height == h && k->O == octaves && k->o_min == first_octave) {
        SiftPtr out = std::move(kept[i]);
        kept.erase(kept.begin() + static_cast<long>(i));
        return out;
      }
    }
  }
  SiftPtr f(vl_sift_new(w, h, octaves, kOctaveResolution, first_octave), &vl_sift_delete);
  // VLFeat does not check its allocations.
  if (f != nullptr && (f->temp == nullptr || f->octave == nullptr || f->dog == nullptr || f->grad == nullptr)) {
    f.reset();
  }
  if (f != nullptr) {
    vl_sift_set_peak_thresh(f.get(), kPeakThreshold);
    vl_sift_set_edge_thresh(f.get(), kEdgeThreshold);
  }
  return f;
}

void GiveBack(SiftPtr f) {
  if (f == nullptr) return;
  std::lock_guard<std::mutex> lock(filters_mutex);
  std::vector<SiftPtr>& kept = KeptFilters();
  kept.push_back(std::move(f));
  if (kept.size() > kKeptFilters) kept.erase(kept.begin());
}

struct Described {
  VlSiftKeypoint key;
  int num_angles = 0;
  double angles[4] = {};
};
// A key's descriptors, one per orientation: kept apart from the keys, since
// most of octave -1's keys are never described.
using Descriptors = std::array<std::array<float, 128>, kMaxOrientations>;

// Orientations and descriptors of keys[begin, end) in f's current octave,
// into descriptors[begin, end). The first key inside the octave's bounds
// fills VLFeat's gradient cache; after it orientations and descriptors only
// read the filter, so the rest run in parallel.
void Describe(VlSiftFilt* f, std::vector<Described>* keys, std::vector<Descriptors>* descriptors, size_t begin,
              size_t end) {
  if (descriptors->size() < end) descriptors->resize(end);
  auto describe = [&](size_t i) {
    Described& d = (*keys)[i];
    d.num_angles = std::min(kMaxOrientations, vl_sift_calc_keypoint_orientations(f, d.angles, &d.key));
    for (int a = 0; a < d.num_angles; ++a) {
      float* out = (*descriptors)[i][a].data();
      vl_sift_calc_keypoint_descriptor(f, out, &d.key, d.angles[a]);
      for (int c = 0; c < 128; ++c) out[c] = std::min(255.0f, 512.0f * out[c]);
    }
  };
  size_t i = begin;
  while (i < end && f->grad_o != f->o_cur) describe(i++);
  cv::parallel_for_(cv::Range(static_cast<int>(i), static_cast<int>(end)), [&](const cv::Range& r) {
    for (int k = r.start; k < r.end; ++k) describe(static_cast<size_t>(k));
  });
}

void Detect(VlSiftFilt* f, std::vector<Described>* out) {
  vl_sift_detect(f);
  const VlSiftKeypoint* keys = vl_sift_get_keypoints(f);
  const int n = vl_sift_get_nkeypoints(f);
  const size_t first = out->size();
  out->resize(first + n);
  for (int i = 0; i < n; ++i) (*out)[first + i].key = keys[i];
}

bool BySigma(const Described& a, const Described& b) { return a.key.sigma > b.key.sigma; }

}  // namespace

void ReleaseKeptSiftFilters() {
  std::vector<SiftPtr> released;
  {
    std::lock_guard<std::mutex> lock(filters_mutex);
    released.swap(KeptFilters());
  }
}

bool DetectSiftVlfeat(const cv::Mat& grey, int max_locations, std::vector<cv::KeyPoint>* keypoints,
                      cv::Mat* descriptors) {
  keypoints->clear();
  cv::Mat image;
  grey.convertTo(image, CV_32F, 1.0 / 255.0);
  // Octave -1 in one filter and octaves 0-2 in another, so that octave -1's
  // pyramid is still there when the coarser octaves are done: its keypoints
  // have the smallest scales, and only as many of them as the cap leaves
  // room for are described (an 8-megapixel image detects about 60000
  // locations and keeps 8000).
  SiftPtr fine = TakeFilter(image.cols, image.rows, 1, kFirstOctave);
  SiftPtr coarse = TakeFilter(image.cols, image.rows, kNumOctaves - 1, 0);
  if (fine == nullptr || coarse == nullptr) return false;
  std::vector<Described> fine_keys, coarse_keys;
  std::vector<Descriptors> fine_descriptors, coarse_descriptors;
  FirstOctave(fine.get(), image);
  Detect(fine.get(), &fine_keys);
  VlSiftFilt* from = fine.get();
  for (int o = 0; o < kNumOctaves + kFirstOctave; ++o) {
    if (!NextOctave(from, coarse.get(), o)) break;
    from = coarse.get();
    const size_t first = coarse_keys.size();
    Detect(coarse.get(), &coarse_keys);
    Describe(coarse.get(), &coarse_keys, &coarse_descriptors, first, coarse_keys.size());
  }
  // The largest scales, counted in locations (COLMAP's max_num_features):
  // the coarser octaves first, then octave -1's by scale while room is left.
  struct Kept {
    const Described* key;
    const Descriptors* descriptors;
  };
  std::vector<Kept> kept;
  for (size_t i = 0; i < coarse_keys.size(); ++i) {
    if (coarse_keys[i].num_angles > 0) kept.push_back({&coarse_keys[i], &coarse_descriptors[i]});
  }
  if (static_cast<int>(kept.size()) >= max_locations) {
    std::stable_sort(kept.begin(), kept.end(), [](const Kept& a, const Kept& b) { return BySigma(*a.key, *b.key); });
    kept.resize(max_locations);
  } else {
    std::stable_sort(fine_keys.begin(), fine_keys.end(), BySigma);
    // Batches of a little more than the room (a few keys have no
    // orientation) until enough of them are oriented.
    size_t next = 0;
    for (size_t oriented = kept.size(); static_cast<int>(oriented) < max_locations && next < fine_keys.size();) {
      const size_t left = static_cast<size_t>(max_locations) - oriented;
      const size_t end = std::min(fine_keys.size(), next + left + left / 8 + 16);
      Describe(fine.get(), &fine_keys, &fine_descriptors, next, end);
      for (size_t i = next; i < end; ++i) oriented += fine_keys[i].num_angles > 0 ? 1 : 0;
      next = end;
    }
    // Taken in scale order once fine_descriptors no longer grows, so that
    // the pointers stay valid.
    for (size_t i = 0; i < next && static_cast<int>(kept.size()) < max_locations; ++i) {
      if (fine_keys[i].num_angles > 0) kept.push_back({&fine_keys[i], &fine_descriptors[i]});
    }
  }
  int rows = 0;
  for (const Kept& k : kept) rows += k.key->num_angles;
  descriptors->create(rows, 128, CV_32F);
  keypoints->reserve(rows);
  for (const Kept& k : kept) {
    const Described& d = *k.key;
    for (int a = 0; a < d.num_angles; ++a) {
      const float angle = static_cast<float>(d.angles[a] * 180.0 / CV_PI);
      keypoints->emplace_back(d.key.x, d.key.y, 2.0f * d.key.sigma, angle, 0.0f, d.key.o);
      std::copy((*k.descriptors)[a].begin(), (*k.descriptors)[a].end(),
                descriptors->ptr<float>(static_cast<int>(keypoints->size()) - 1));
    }
  }
  GiveBack(std::move(fine));
  GiveBack(std::move(coarse));
  return true;
}

}  // namespace rise::internal
