// SPDX-License-Identifier: BSD-3-Clause
#include "loop_detection.h"

#include <algorithm>

namespace rise::internal {

DescriptorMatrix SampleRows(const DescriptorMatrix& descriptors, int size) {
  const int rows = descriptors.rows();
  const int take = std::max(0, std::min(rows, size));
  std::vector<int> picked(take);
  for (int i = 0; i < take; ++i) picked[i] = static_cast<int>(static_cast<long long>(i) * rows / take);
  return descriptors.Rows(picked);
}

double SharedFraction(const DescriptorMatrix& sample, const FeatureIndex& index, double ratio) {
  if (sample.empty() || index.empty()) return 0.0;
  std::vector<std::vector<DescriptorMatch>> knn;
  index.Knn(sample, 2, &knn);
  int passed = 0;
  for (const std::vector<DescriptorMatch>& m : knn) {
    if (m.size() == 2 && m[0].distance < ratio * m[1].distance) ++passed;
  }
  return static_cast<double>(passed) / sample.rows();
}

std::vector<LoopCandidate> FindLoopCandidates(int view, int first_in_window, const SfmOptions& options,
                                              const Scene& scene) {
  std::vector<LoopCandidate> out;
  if (options.loop_candidates <= 0 || first_in_window <= 0) return out;
  const View& v = scene.views[view];
  const DescriptorMatrix sample = SampleRows(v.features.descriptors, options.loop_sample);
  // At most kMaxScored older views, evenly spaced: a place is seen by runs
  // of consecutive views, so a sparse scan still meets it, and the scan
  // costs a bounded number of lookups per view however long the sequence.
  constexpr int kMaxScored = 32;
  std::vector<int> older;
  for (int o = 0; o < first_in_window; ++o) {
    const View& w = scene.views[o];
    if (w.usable && w.registered && w.index != nullptr) older.push_back(o);
  }
  const int scored = std::min(static_cast<int>(older.size()), kMaxScored);
  for (int k = 0; k < scored; ++k) {
    const int o = older[static_cast<size_t>(static_cast<long long>(k) * older.size() / scored)];
    const double shared = SharedFraction(sample, *scene.views[o].index, options.matching.ratio);
    if (shared >= options.loop_min_shared) out.push_back({o, shared});
  }
  std::sort(out.begin(), out.end(), [](const LoopCandidate& a, const LoopCandidate& b) {
    return a.shared != b.shared ? a.shared > b.shared : a.view < b.view;
  });
  if (static_cast<int>(out.size()) > options.loop_candidates) out.resize(options.loop_candidates);
  return out;
}

}  // namespace rise::internal
