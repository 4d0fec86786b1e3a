// SPDX-License-Identifier: BSD-3-Clause
#include "rise/core/parallel.h"

#include <algorithm>
#include <condition_variable>
#include <deque>
#include <memory>
#include <mutex>
#include <thread>
#include <vector>

namespace rise {
namespace {

// Persistent workers: a BA iteration runs several parallel loops of a few
// milliseconds each, where spawning threads per loop would be visible.
class Pool {
 public:
  static Pool& Instance() {
    static Pool pool;
    return pool;
  }

  void EnsureWorkers(int n) {
    std::lock_guard<std::mutex> lock(mutex_);
    while (static_cast<int>(workers_.size()) < n) workers_.emplace_back([this] { Work(); });
  }

  void Submit(std::function<void()> task) {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      tasks_.push_back(std::move(task));
    }
    cv_.notify_one();
  }

  ~Pool() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stop_ = true;
    }
    cv_.notify_all();
    for (auto& w : workers_) w.join();
  }

 private:
  void Work() {
    for (;;) {
      std::function<void()> task;
      {
        std::unique_lock<std::mutex> lock(mutex_);
        cv_.wait(lock, [this] { return stop_ || !tasks_.empty(); });
        if (stop_ && tasks_.empty()) return;
        task = std::move(tasks_.front());
        tasks_.pop_front();
      }
      task();
    }
  }

  std::mutex mutex_;
  std::condition_variable cv_;
  std::deque<std::function<void()>> tasks_;
  std::vector<std::thread> workers_;
  bool stop_ = false;
};

}  // namespace

int NumChunks(int n, int num_threads) {
  if (n <= 0) return 1;
  return std::max(1, std::min(num_threads, n));
}

void ParallelFor(int n, int num_threads, const std::function<void(int, int, int)>& fn) {
  if (n <= 0) return;
  const int chunks = NumChunks(n, num_threads);
  if (chunks == 1) {
    fn(0, n, 0);
    return;
  }
  Pool& pool = Pool::Instance();
  pool.EnsureWorkers(chunks - 1);
  std::mutex done_mutex;
  std::condition_variable done_cv;
  int remaining = chunks - 1;
  auto range = [&](int c, int* b, int* e) {
    *b = static_cast<int>(static_cast<long long>(n) * c / chunks);
    *e = static_cast<int>(static_cast<long long>(n) * (c + 1) / chunks);
  };
  for (int c = 1; c < chunks; ++c) {
    pool.Submit([&, c] {
      int b, e;
      range(c, &b, &e);
      fn(b, e, c);
      std::lock_guard<std::mutex> lock(done_mutex);
      if (--remaining == 0) done_cv.notify_one();
    });
  }
  int b, e;
  range(0, &b, &e);
  fn(b, e, 0);
  std::unique_lock<std::mutex> lock(done_mutex);
  done_cv.wait(lock, [&] { return remaining == 0; });
}

}  // namespace rise
