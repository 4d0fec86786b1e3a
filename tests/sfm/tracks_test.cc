// SPDX-License-Identifier: BSD-3-Clause
// TrackBuilder: chains of matches become one track; components with two
// features of one image are split, nearest images first; min_length; the
// result does not depend on match order or repeats; random ground-truth
// tracks are recovered exactly from their pairwise matches.
#include "rise/sfm/tracks.h"

#include <algorithm>
#include <random>
#include <utility>
#include <vector>

#include <gtest/gtest.h>

namespace rise {
namespace {

std::vector<FeatureRef> Features(const Track& t) { return t.features; }

bool SameTracks(const TrackSet& a, const TrackSet& b) {
  if (a.tracks.size() != b.tracks.size()) return false;
  for (size_t i = 0; i < a.tracks.size(); ++i) {
    if (a.tracks[i].features != b.tracks[i].features) return false;
  }
  return true;
}

TEST(TrackBuilderTest, ChainsMatchesAcrossImages) {
  TrackBuilder builder;
  builder.AddMatches(0, 1, {{5, 7}, {1, 2}});
  builder.AddMatches(2, 1, {{3, 7}});
  const TrackSet set = builder.Build();
  ASSERT_EQ(set.tracks.size(), 2u);
  EXPECT_EQ(Features(set.tracks[0]), (std::vector<FeatureRef>{{0, 1}, {1, 2}}));
  EXPECT_EQ(Features(set.tracks[1]), (std::vector<FeatureRef>{{0, 5}, {1, 7}, {2, 3}}));
  EXPECT_EQ(set.num_inconsistent_split, 0);
  EXPECT_EQ(set.num_short_dropped, 0);
  EXPECT_EQ(builder.num_features(), 5);
}

TEST(TrackBuilderTest, ComponentsWithTwoFeaturesInOneImageAreSplitNearestImagesFirst) {
  TrackBuilder builder;
  builder.AddMatches(0, 1, {{5, 7}, {9, 9}});
  builder.AddMatches(1, 2, {{7, 3}, {9, 4}});
  builder.AddMatches(0, 2, {{6, 3}});  // joins (0, 6) to the track holding (0, 5).
  const TrackSet set = builder.Build();
  // The matches between neighbouring images keep (0, 5), (1, 7), (2, 3);
  // (0, 6) is left alone, too short to be a track.
  ASSERT_EQ(set.tracks.size(), 2u);
  EXPECT_EQ(Features(set.tracks[0]), (std::vector<FeatureRef>{{0, 5}, {1, 7}, {2, 3}}));
  EXPECT_EQ(Features(set.tracks[1]), (std::vector<FeatureRef>{{0, 9}, {1, 9}, {2, 4}}));
  EXPECT_EQ(set.num_inconsistent_split, 1);
  EXPECT_EQ(set.num_short_dropped, 1);
  // The component they were split from is kept whole, for track completion;
  // the other track was a whole component.
  ASSERT_EQ(set.split_components.size(), 1u);
  EXPECT_EQ(Features(set.split_components[0]), (std::vector<FeatureRef>{{0, 5}, {0, 6}, {1, 7}, {2, 3}}));
  EXPECT_EQ(set.component, (std::vector<int>{0, -1}));

  // The same matches in another order split the same way.
  TrackBuilder reversed;
  reversed.AddMatches(0, 2, {{6, 3}});
  reversed.AddMatches(1, 2, {{9, 4}, {7, 3}});
  reversed.AddMatches(0, 1, {{9, 9}, {5, 7}});
  const TrackSet again = reversed.Build();
  ASSERT_EQ(again.tracks.size(), 2u);
  EXPECT_EQ(Features(again.tracks[0]), Features(set.tracks[0]));
  EXPECT_EQ(Features(again.tracks[1]), Features(set.tracks[1]));
  ASSERT_EQ(again.split_components.size(), 1u);
  EXPECT_EQ(Features(again.split_components[0]), Features(set.split_components[0]));
  EXPECT_EQ(again.component, set.component);

  // One feature matched to two features of the same image: the first of
  // them (by feature) keeps it.
  TrackBuilder fork;
  fork.AddMatches(0, 1, {{1, 2}, {1, 1}});
  const TrackSet forked = fork.Build();
  ASSERT_EQ(forked.tracks.size(), 1u);
  EXPECT_EQ(Features(forked.tracks[0]), (std::vector<FeatureRef>{{0, 1}, {1, 1}}));
  EXPECT_EQ(forked.num_inconsistent_split, 1);

  // A chain whose ends meet in one image: a long track survives the split.
  TrackBuilder chain;
  for (int i = 0; i < 6; ++i) chain.AddMatches(i, i + 1, {{0, 0}});
  chain.AddMatches(6, 0, {{0, 1}});  // a wrong match back to another feature of image 0.
  const TrackSet long_track = chain.Build();
  ASSERT_EQ(long_track.tracks.size(), 1u);
  EXPECT_EQ(long_track.tracks[0].features.size(), 7u);
}

TEST(TrackBuilderTest, MinLengthAndRebuildingAfterMoreMatches) {
  TrackBuilder builder;
  builder.AddMatches(0, 1, {{0, 0}, {1, 1}});
  TrackOptions options;
  options.min_length = 3;
  TrackSet set = builder.Build(options);
  EXPECT_TRUE(set.tracks.empty());
  EXPECT_EQ(set.num_short_dropped, 2);
  builder.AddMatches(1, 2, {{1, 8}});
  set = builder.Build(options);
  ASSERT_EQ(set.tracks.size(), 1u);
  EXPECT_EQ(Features(set.tracks[0]), (std::vector<FeatureRef>{{0, 1}, {1, 1}, {2, 8}}));
  EXPECT_EQ(set.num_short_dropped, 1);
}

// Ground truth: 2000 points, each seen in a random run of 2-8 of 30 images with
// distinct feature ids per image; matches between every pair of its
// observations (as exhaustive matching would give), shuffled and repeated.
TEST(TrackBuilderTest, RecoversRandomTracksInAnyOrder) {
  std::mt19937 rng(17);
  const int kImages = 30;
  std::vector<int> next_feature(kImages, 0);
  std::vector<std::vector<FeatureRef>> truth;
  struct Match {
    int a, b, fa, fb;
  };
  std::vector<Match> matches;
  for (int p = 0; p < 2000; ++p) {
    const int length = 2 + static_cast<int>(rng() % 7);
    const int first = static_cast<int>(rng() % (kImages - length + 1));
    std::vector<FeatureRef> track;
    for (int i = first; i < first + length; ++i) track.push_back({i, next_feature[i]++});
    for (size_t i = 0; i < track.size(); ++i) {
      for (size_t j = i + 1; j < track.size(); ++j) {
        matches.push_back({track[i].image, track[j].image, track[i].feature, track[j].feature});
      }
    }
    truth.push_back(track);
  }
  const auto build = [&](std::vector<Match> ms) {
    std::shuffle(ms.begin(), ms.end(), rng);
    TrackBuilder builder;
    for (const Match& m : ms) {
      if (rng() % 2) {
        builder.AddMatches(m.a, m.b, {{m.fa, m.fb}});
      } else {
        builder.AddMatches(m.b, m.a, {{m.fb, m.fa}});
      }
    }
    return builder.Build();
  };
  const TrackSet a = build(matches);
  std::vector<Match> repeated = matches;
  repeated.insert(repeated.end(), matches.begin(), matches.begin() + matches.size() / 3);
  const TrackSet b = build(repeated);
  EXPECT_TRUE(SameTracks(a, b));
  EXPECT_EQ(a.num_inconsistent_split, 0);
  std::sort(truth.begin(), truth.end(), [](const auto& x, const auto& y) { return x.front() < y.front(); });
  ASSERT_EQ(a.tracks.size(), truth.size());
  for (size_t i = 0; i < truth.size(); ++i) EXPECT_EQ(a.tracks[i].features, truth[i]) << "track " << i;
}

}  // namespace
}  // namespace rise
