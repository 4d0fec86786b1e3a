// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_CORE_STATISTICS_H_
#define RISE_CORE_STATISTICS_H_

#include <vector>

namespace rise {

// Nearest-rank percentile (p in [0, 1]) of an unsorted sample; 0 when empty.
// Reports and benchmarks quote these, so they must agree on the definition.
double Percentile(std::vector<double> sample, double p);

// The median (the mean of the middle two for an even count); 0 when empty.
double Median(std::vector<double> sample);

}  // namespace rise

#endif  // RISE_CORE_STATISTICS_H_
