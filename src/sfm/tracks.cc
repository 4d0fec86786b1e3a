// SPDX-License-Identifier: BSD-3-Clause
#include "rise/sfm/tracks.h"

#include <algorithm>

#include "rise/core/check.h"

namespace rise {

int TrackBuilder::Index(const FeatureRef& f) {
  const int64_t key = (static_cast<int64_t>(f.image) << 32) | static_cast<uint32_t>(f.feature);
  const auto [it, inserted] = index_.emplace(key, static_cast<int>(features_.size()));
  if (inserted) {
    features_.push_back(f);
    parent_.push_back(it->second);
  }
  return it->second;
}

int TrackBuilder::Find(int i) const {
  while (parent_[i] != i) {
    parent_[i] = parent_[parent_[i]];  // path halving keeps the trees shallow without recursion.
    i = parent_[i];
  }
  return i;
}

void TrackBuilder::AddMatches(int image_a, int image_b, const std::vector<std::pair<int, int>>& matches) {
  RISE_CHECK(image_a >= 0 && image_b >= 0 && image_a != image_b)
      << "TrackBuilder::AddMatches: images " << image_a << ", " << image_b;
  for (const auto& [fa, fb] : matches) {
    RISE_CHECK(fa >= 0 && fb >= 0) << "TrackBuilder::AddMatches: features " << fa << ", " << fb;
    const int a = Find(Index({image_a, fa}));
    const int b = Find(Index({image_b, fb}));
    // Union by the smaller root: deterministic, and good enough with path halving.
    if (a != b) parent_[std::max(a, b)] = std::min(a, b);
  }
}

TrackSet TrackBuilder::Build(const TrackOptions& options) const {
  std::unordered_map<int, int> component_of_root;
  std::vector<Track> components;
  for (int i = 0; i < static_cast<int>(features_.size()); ++i) {
    const auto [it, inserted] = component_of_root.emplace(Find(i), static_cast<int>(components.size()));
    if (inserted) components.emplace_back();
    components[it->second].features.push_back(features_[i]);
  }
  TrackSet set;
  for (Track& track : components) {
    std::sort(track.features.begin(), track.features.end());
    const bool inconsistent = std::adjacent_find(track.features.begin(), track.features.end(),
                                                 [](const FeatureRef& a, const FeatureRef& b) {
                                                   return a.image == b.image;
                                                 }) != track.features.end();
    if (inconsistent) {
      ++set.num_inconsistent_dropped;
    } else if (static_cast<int>(track.features.size()) < options.min_length) {
      ++set.num_short_dropped;
    } else {
      set.tracks.push_back(std::move(track));
    }
  }
  std::sort(set.tracks.begin(), set.tracks.end(),
            [](const Track& a, const Track& b) { return a.features.front() < b.features.front(); });
  return set;
}

}  // namespace rise
