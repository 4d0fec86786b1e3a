// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_SFM_TRACKS_H_
#define RISE_SFM_TRACKS_H_

#include <cstdint>
#include <unordered_map>
#include <utility>
#include <vector>

namespace rise {

// One detected feature: its image and its index among that image's features.
struct FeatureRef {
  int image = 0;
  int feature = 0;
  bool operator==(const FeatureRef& o) const { return image == o.image && feature == o.feature; }
  bool operator<(const FeatureRef& o) const { return image != o.image ? image < o.image : feature < o.feature; }
};

// The features of one 3-D point, at most one per image, sorted by image.
struct Track {
  std::vector<FeatureRef> features;
};

struct TrackOptions {
  int min_length = 2;  // tracks seen in fewer images are left out (a 1-image track is no constraint).
};

struct TrackSet {
  // Sorted by their first feature, so the result does not depend on the order matches were added.
  std::vector<Track> tracks;
  // Every feature of each component that was split (sorted by first feature,
  // two or more per image), and per track its index there (-1: the track is
  // a whole component). A point on one part may still take the others'
  // features where they reproject (track completion across the split).
  std::vector<Track> split_components;
  std::vector<int> component;
  int num_inconsistent_split = 0;  // connected components with two features in one image.
  int num_short_dropped = 0;       // tracks (consistent components or parts) shorter than min_length.
};

// Chains pairwise feature matches into tracks with union-find (near O(n) in
// the number of matches). A component holding two features of one image has
// a wrong or ambiguous match somewhere; it is split, not dropped: its
// matches join features again, those between the nearest images first,
// wherever the part keeps one feature per image. Dropping such components
// whole lost the longest tracks (KITTI: 657 components holding 11.4k of 86k
// tracked features); a wrong match that survives the split still has to
// reproject within the triangulation threshold to become an observation.
// Matches may arrive in any order and repeat.
class TrackBuilder {
 public:
  // Matches (feature in image_a, feature in image_b) between two different
  // images; ids are non-negative (else RISE_CHECK: matches come from code).
  void AddMatches(int image_a, int image_b, const std::vector<std::pair<int, int>>& matches);
  // The tracks of every match added so far (can be called again after more matches).
  TrackSet Build(const TrackOptions& options = TrackOptions()) const;
  int num_features() const { return static_cast<int>(features_.size()); }

 private:
  int Index(const FeatureRef& f);
  int Find(int i) const;
  // The consistent parts of one component, from its matches (nodes).
  std::vector<Track> Split(const std::vector<std::pair<int, int>>& edges) const;

  std::unordered_map<int64_t, int> index_;  // (image << 32 | feature) -> node.
  std::vector<FeatureRef> features_;        // node -> feature.
  mutable std::vector<int> parent_;         // union-find forest, path-halved on Find.
  std::vector<std::pair<int, int>> edges_;  // every match (nodes, smaller first), for Split.
};

}  // namespace rise

#endif  // RISE_SFM_TRACKS_H_
