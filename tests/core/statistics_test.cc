// SPDX-License-Identifier: BSD-3-Clause
#include "rise/core/statistics.h"

#include <gtest/gtest.h>

namespace rise {
namespace {

TEST(StatisticsTest, PercentileIsTheNearestRankOfTheSortedSample) {
  const std::vector<double> v = {5.0, 1.0, 4.0, 2.0, 3.0};
  EXPECT_EQ(Percentile(v, 0.0), 1.0);
  EXPECT_EQ(Percentile(v, 0.5), 3.0);
  EXPECT_EQ(Percentile(v, 0.95), 5.0);  // rank 0.95 * 4 = 3.8 rounds to the last.
  EXPECT_EQ(Percentile(v, 0.6), 3.0);   // 2.4 rounds to rank 2.
  EXPECT_EQ(Percentile(v, 0.65), 4.0);  // 2.6 rounds to rank 3.
  EXPECT_EQ(Percentile(v, 1.0), 5.0);
  EXPECT_EQ(Percentile(v, 2.0), 5.0);   // out of range: clamped.
  EXPECT_EQ(Percentile({}, 0.5), 0.0);
}

TEST(StatisticsTest, MedianAveragesTheMiddleTwoOfAnEvenCount) {
  EXPECT_EQ(Median({3.0, 1.0, 2.0}), 2.0);
  EXPECT_EQ(Median({4.0, 1.0, 3.0, 2.0}), 2.5);
  EXPECT_EQ(Median({7.0}), 7.0);
  EXPECT_EQ(Median({}), 0.0);
}

}  // namespace
}  // namespace rise
