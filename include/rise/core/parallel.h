// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_CORE_PARALLEL_H_
#define RISE_CORE_PARALLEL_H_

#include <functional>

namespace rise {

// Runs fn(begin, end, thread_index) over [0, n) split into num_threads
// contiguous chunks of (nearly) equal size, in a process-wide pool of
// persistent workers, and waits. The split depends only on n and num_threads,
// so per-thread partial sums reduced in thread order are deterministic for a
// given thread count. num_threads <= 1 (or tiny n) runs inline. fn must not
// call ParallelFor itself (the pool's workers would wait on each other).
void ParallelFor(int n, int num_threads, const std::function<void(int begin, int end, int thread)>& fn);

// Number of chunks ParallelFor will use for (n, num_threads): the size of any
// per-thread scratch array.
int NumChunks(int n, int num_threads);

}  // namespace rise

#endif  // RISE_CORE_PARALLEL_H_
