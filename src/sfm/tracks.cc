// SPDX-License-Identifier: BSD-3-Clause
#include "rise/sfm/tracks.h"

#include <algorithm>
#include <cstdlib>
#include <iterator>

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
    const int na = Index({image_a, fa}), nb = Index({image_b, fb});
    edges_.emplace_back(std::min(na, nb), std::max(na, nb));
    const int a = Find(na);
    const int b = Find(nb);
    // Union by the smaller root: deterministic, and good enough with path halving.
    if (a != b) parent_[std::max(a, b)] = std::min(a, b);
  }
}

namespace {

bool Before(const FeatureRef& a0, const FeatureRef& a1, const FeatureRef& b0, const FeatureRef& b1) {
  const int ga = std::abs(a0.image - a1.image), gb = std::abs(b0.image - b1.image);
  if (ga != gb) return ga < gb;
  if (!(a0 == b0)) return a0 < b0;
  return a1 < b1;
}

bool Disjoint(const std::vector<int>& a, const std::vector<int>& b) {
  size_t i = 0, j = 0;
  while (i < a.size() && j < b.size()) {
    if (a[i] == b[j]) return false;
    a[i] < b[j] ? ++i : ++j;
  }
  return true;
}

}  // namespace

// A component with two features of one image is split: its matches join
// features again, nearest images first, wherever that keeps at most one
// feature per image. The order depends only on the features, so the split
// does not depend on the order matches arrived in.
std::vector<Track> TrackBuilder::Split(const std::vector<std::pair<int, int>>& edges) const {
  std::vector<std::pair<int, int>> order = edges;
  std::sort(order.begin(), order.end(), [&](const std::pair<int, int>& x, const std::pair<int, int>& y) {
    FeatureRef x0 = features_[x.first], x1 = features_[x.second];
    FeatureRef y0 = features_[y.first], y1 = features_[y.second];
    if (x1 < x0) std::swap(x0, x1);
    if (y1 < y0) std::swap(y0, y1);
    return Before(x0, x1, y0, y1);
  });
  order.erase(std::unique(order.begin(), order.end()), order.end());
  std::unordered_map<int, int> local;  // node -> index in parent / images.
  std::vector<int> parent, node_of;
  std::vector<std::vector<int>> images;  // per root: its images, sorted.
  auto id = [&](int node) {
    const auto [it, inserted] = local.emplace(node, static_cast<int>(parent.size()));
    if (inserted) {
      parent.push_back(it->second);
      node_of.push_back(node);
      images.push_back({features_[node].image});
    }
    return it->second;
  };
  auto find = [&](int i) {
    while (parent[i] != i) i = parent[i] = parent[parent[i]];
    return i;
  };
  for (const auto& [na, nb] : order) {
    const int a = find(id(na)), b = find(id(nb));
    if (a == b || !Disjoint(images[a], images[b])) continue;
    const int keep = std::min(a, b), gone = std::max(a, b);
    parent[gone] = keep;
    std::vector<int> merged;
    std::merge(images[keep].begin(), images[keep].end(), images[gone].begin(), images[gone].end(),
               std::back_inserter(merged));
    images[keep].swap(merged);
    images[gone].clear();
  }
  std::unordered_map<int, int> track_of_root;
  std::vector<Track> out;
  for (size_t i = 0; i < parent.size(); ++i) {
    const auto [it, inserted] = track_of_root.emplace(find(static_cast<int>(i)), static_cast<int>(out.size()));
    if (inserted) out.emplace_back();
    out[it->second].features.push_back(features_[node_of[i]]);
  }
  for (Track& t : out) std::sort(t.features.begin(), t.features.end());
  return out;
}

TrackSet TrackBuilder::Build(const TrackOptions& options) const {
  std::unordered_map<int, int> component_of_root;
  std::vector<Track> components;
  std::vector<int> component_of_node(features_.size());
  for (int i = 0; i < static_cast<int>(features_.size()); ++i) {
    const auto [it, inserted] = component_of_root.emplace(Find(i), static_cast<int>(components.size()));
    if (inserted) components.emplace_back();
    components[it->second].features.push_back(features_[i]);
    component_of_node[i] = it->second;
  }
  std::vector<char> inconsistent(components.size(), 0);
  for (size_t c = 0; c < components.size(); ++c) {
    Track& track = components[c];
    std::sort(track.features.begin(), track.features.end());
    inconsistent[c] = std::adjacent_find(track.features.begin(), track.features.end(),
                                         [](const FeatureRef& a, const FeatureRef& b) {
                                           return a.image == b.image;
                                         }) != track.features.end();
  }
  std::unordered_map<int, std::vector<std::pair<int, int>>> edges_of;  // inconsistent component -> its matches.
  for (const auto& e : edges_) {
    const int c = component_of_node[e.first];
    if (inconsistent[c]) edges_of[c].push_back(e);
  }
  TrackSet set;
  std::vector<std::pair<Track, int>> kept;  // track, index in set.split_components (or -1).
  auto keep = [&](Track&& track, int split) {
    if (static_cast<int>(track.features.size()) < options.min_length) {
      ++set.num_short_dropped;
    } else {
      kept.emplace_back(std::move(track), split);
    }
  };
  // Components in the order of their first features, so split_components
  // comes out sorted whatever order the matches came in; the tracks are
  // sorted at the end (a split component's parts start at different features).
  auto first = [](const Track& a, const Track& b) { return a.features.front() < b.features.front(); };
  std::vector<int> by_first(components.size());
  for (size_t c = 0; c < by_first.size(); ++c) by_first[c] = static_cast<int>(c);
  std::sort(by_first.begin(), by_first.end(), [&](int a, int b) { return first(components[a], components[b]); });
  for (int c : by_first) {
    if (!inconsistent[c]) {
      keep(std::move(components[c]), -1);
      continue;
    }
    ++set.num_inconsistent_split;
    const int split = static_cast<int>(set.split_components.size());
    for (Track& part : Split(edges_of[c])) keep(std::move(part), split);
    set.split_components.push_back(std::move(components[c]));
  }
  std::sort(kept.begin(), kept.end(), [&](const auto& a, const auto& b) { return first(a.first, b.first); });
  for (auto& [track, split] : kept) {
    set.tracks.push_back(std::move(track));
    set.component.push_back(split);
  }
  return set;
}

}  // namespace rise
