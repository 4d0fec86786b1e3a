// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_CORE_TIMER_H_
#define RISE_CORE_TIMER_H_

#include <chrono>

namespace rise {

// Wall-clock stopwatch (steady clock), in seconds.
class Timer {
 public:
  Timer() : start_(std::chrono::steady_clock::now()) {}
  double ElapsedSeconds() const {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  }
  void Reset() { start_ = std::chrono::steady_clock::now(); }

 private:
  std::chrono::steady_clock::time_point start_;
};

}  // namespace rise

#endif  // RISE_CORE_TIMER_H_
