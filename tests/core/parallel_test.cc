// SPDX-License-Identifier: BSD-3-Clause
// ParallelFor: every index of [0, n) exactly once, in NumChunks contiguous
// chunks, one call per chunk index, a split that depends only on (n, threads).
#include "rise/core/parallel.h"

#include <algorithm>
#include <atomic>
#include <mutex>
#include <thread>
#include <utility>
#include <vector>

#include <gtest/gtest.h>

namespace rise {
namespace {

struct Chunk {
  int begin = -1, end = -1, calls = 0;
};

// Runs ParallelFor(n, threads) and records each chunk index's range and the
// number of times each index of [0, n) was visited.
std::vector<Chunk> RunAndRecord(int n, int threads, std::vector<int>* visits) {
  const int chunks = NumChunks(n, threads);
  std::vector<Chunk> seen(chunks);
  std::vector<std::atomic<int>> counts(std::max(n, 0));
  std::atomic<int> bad_thread{0};
  std::mutex mutex;
  ParallelFor(n, threads, [&](int begin, int end, int thread) {
    if (thread < 0 || thread >= chunks) {
      ++bad_thread;
      return;
    }
    for (int i = begin; i < end; ++i) ++counts[i];
    std::lock_guard<std::mutex> lock(mutex);
    seen[thread].begin = begin, seen[thread].end = end;
    ++seen[thread].calls;
  });
  EXPECT_EQ(bad_thread.load(), 0) << "thread index outside [0, NumChunks)";
  visits->assign(counts.size(), 0);
  for (size_t i = 0; i < counts.size(); ++i) (*visits)[i] = counts[i].load();
  return seen;
}

TEST(ParallelTest, NumChunks) {
  EXPECT_EQ(NumChunks(0, 4), 1);  // Always >= 1: a valid scratch-array size.
  EXPECT_EQ(NumChunks(-3, 4), 1);
  EXPECT_EQ(NumChunks(10, 1), 1);
  EXPECT_EQ(NumChunks(10, 0), 1);
  EXPECT_EQ(NumChunks(10, -2), 1);
  EXPECT_EQ(NumChunks(10, 4), 4);
  EXPECT_EQ(NumChunks(3, 8), 3);  // Never more chunks than items.
  EXPECT_EQ(NumChunks(1, 8), 1);
}

TEST(ParallelTest, CoversTheRangeExactlyOnceInContiguousChunks) {
  for (int n : {1, 2, 3, 5, 7, 16, 100, 1001, 4097}) {
    for (int threads : {-1, 0, 1, 2, 3, 4, 7, 8, 16}) {
      SCOPED_TRACE(::testing::Message() << "n " << n << " threads " << threads);
      std::vector<int> visits;
      const std::vector<Chunk> chunks = RunAndRecord(n, threads, &visits);
      ASSERT_EQ(static_cast<int>(chunks.size()), NumChunks(n, threads));
      for (int i = 0; i < n; ++i) ASSERT_EQ(visits[i], 1) << "index " << i;
      // Chunk c is [begin_c, end_c), chunk c + 1 starts where c ends, sizes
      // differ by at most one and none is empty.
      int expected_begin = 0, min_size = n, max_size = 0;
      for (size_t c = 0; c < chunks.size(); ++c) {
        EXPECT_EQ(chunks[c].calls, 1) << "chunk " << c;
        EXPECT_EQ(chunks[c].begin, expected_begin) << "chunk " << c;
        EXPECT_GT(chunks[c].end, chunks[c].begin) << "chunk " << c;
        expected_begin = chunks[c].end;
        min_size = std::min(min_size, chunks[c].end - chunks[c].begin);
        max_size = std::max(max_size, chunks[c].end - chunks[c].begin);
      }
      EXPECT_EQ(expected_begin, n);
      EXPECT_LE(max_size - min_size, 1);
    }
  }
}

TEST(ParallelTest, EmptyRangeNeverCallsTheFunction) {
  for (int threads : {1, 2, 8}) {
    int calls = 0;
    ParallelFor(0, threads, [&](int, int, int) { ++calls; });
    ParallelFor(-5, threads, [&](int, int, int) { ++calls; });
    EXPECT_EQ(calls, 0) << "threads " << threads;
  }
}

TEST(ParallelTest, OneThreadRunsInlineOnTheCaller) {
  const std::thread::id caller = std::this_thread::get_id();
  for (int threads : {0, 1}) {
    std::vector<std::pair<int, int>> ranges;
    bool on_caller = true;
    ParallelFor(37, threads, [&](int begin, int end, int thread) {
      on_caller = on_caller && std::this_thread::get_id() == caller;
      EXPECT_EQ(thread, 0);
      ranges.emplace_back(begin, end);
    });
    EXPECT_TRUE(on_caller);
    ASSERT_EQ(ranges.size(), 1u);
    EXPECT_EQ(ranges[0], std::make_pair(0, 37));
  }
}

TEST(ParallelTest, FewerItemsThanThreads) {
  std::vector<int> visits;
  const std::vector<Chunk> chunks = RunAndRecord(3, 8, &visits);
  ASSERT_EQ(chunks.size(), 3u);
  for (int c = 0; c < 3; ++c) {
    EXPECT_EQ(chunks[c].begin, c);
    EXPECT_EQ(chunks[c].end, c + 1);
  }
}

TEST(ParallelTest, ChunkingIsDeterministic) {
  for (int n : {10, 999, 12345}) {
    for (int threads : {2, 3, 4, 8}) {
      std::vector<int> visits;
      const std::vector<Chunk> first = RunAndRecord(n, threads, &visits);
      for (int run = 0; run < 20; ++run) {
        const std::vector<Chunk> again = RunAndRecord(n, threads, &visits);
        ASSERT_EQ(again.size(), first.size());
        for (size_t c = 0; c < first.size(); ++c) {
          EXPECT_EQ(again[c].begin, first[c].begin) << "n " << n << " threads " << threads << " chunk " << c;
          EXPECT_EQ(again[c].end, first[c].end) << "n " << n << " threads " << threads << " chunk " << c;
        }
      }
    }
  }
}

TEST(ParallelTest, PerThreadPartialSumsReduceBitwiseIdentically) {
  // Values of mixed magnitude, so that a different summation order would
  // change the last bits.
  const int n = 100000;
  std::vector<double> x(n);
  for (int i = 0; i < n; ++i) x[i] = 1.0 / (1.0 + i) + (i % 7 == 0 ? 1e8 : 0.0);
  for (int threads : {2, 3, 4}) {
    auto sum = [&] {
      std::vector<double> partial(NumChunks(n, threads), 0.0);
      ParallelFor(n, threads, [&](int begin, int end, int thread) {
        double s = 0.0;
        for (int i = begin; i < end; ++i) s += x[i];
        partial[thread] = s;
      });
      double total = 0.0;
      for (double p : partial) total += p;
      return total;
    };
    const double first = sum();
    for (int run = 0; run < 20; ++run) EXPECT_EQ(sum(), first) << "threads " << threads;
  }
}

TEST(ParallelTest, WaitsForEveryChunkBeforeReturning) {
  for (int round = 0; round < 50; ++round) {
    std::atomic<int> done{0};
    ParallelFor(64, 4, [&](int begin, int end, int) {
      if (begin > 0) std::this_thread::yield();
      done += end - begin;
    });
    ASSERT_EQ(done.load(), 64);
  }
}

TEST(ParallelTest, ConcurrentCallersShareThePool) {
  // Two threads using the process-wide pool at once each get their own,
  // complete result.
  auto work = [](int seed, long long* out) {
    long long total = 0;
    for (int round = 0; round < 50; ++round) {
      const int n = 1000 + seed + round;
      std::vector<long long> partial(NumChunks(n, 3), 0);
      ParallelFor(n, 3, [&](int begin, int end, int thread) {
        for (int i = begin; i < end; ++i) partial[thread] += i;
      });
      for (long long p : partial) total += p;
      total -= static_cast<long long>(n) * (n - 1) / 2;
    }
    *out = total;
  };
  long long a = -1, b = -1;
  std::thread t1(work, 1, &a), t2(work, 7, &b);
  t1.join();
  t2.join();
  EXPECT_EQ(a, 0);
  EXPECT_EQ(b, 0);
}

}  // namespace
}  // namespace rise
