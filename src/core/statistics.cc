// SPDX-License-Identifier: BSD-3-Clause
#include "rise/core/statistics.h"

#include <algorithm>
#include <cstddef>

namespace rise {

double Percentile(std::vector<double> sample, double p) {
  if (sample.empty()) return 0.0;
  std::sort(sample.begin(), sample.end());
  const double rank = std::clamp(p, 0.0, 1.0) * static_cast<double>(sample.size() - 1) + 0.5;
  return sample[std::min(static_cast<std::size_t>(rank), sample.size() - 1)];
}

double Median(std::vector<double> sample) {
  if (sample.empty()) return 0.0;
  std::sort(sample.begin(), sample.end());
  const std::size_t n = sample.size();
  return n % 2 == 1 ? sample[n / 2] : 0.5 * (sample[n / 2 - 1] + sample[n / 2]);
}

}  // namespace rise
