// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_SRC_SFM_RETRIANGULATION_H_
#define RISE_SRC_SFM_RETRIANGULATION_H_

#include <vector>

#include "rise/sfm/incremental_sfm.h"

#include "scene.h"

namespace rise::internal {

// Repairs points that fit badly as the estimate moves (see
// OnlineRunOptions::retriangulate), remembering between passes which update
// it last looked at, so that each pass visits only what moved since.
class Retriangulator {
 public:
  // Moves each estimated point that, or one of whose views, moved since the
  // last pass, and that fits worse than retriangulate_min_objective per
  // observation, to its refined triangulation where that gains
  // retriangulate_min_gain of its objective; only before new variables are
  // staged. Parallel over points (options.incremental.num_threads).
  // Returns how many moved.
  int Run(const SfmOptions& options, Scene* scene);

 private:
  int retriangulated_through_ = -1;  // updates done at the last pass (-1: none yet).
  std::vector<double> snapshot_;     // the pass's parameter snapshot, kept (no allocation per view).
};

}  // namespace rise::internal

#endif  // RISE_SRC_SFM_RETRIANGULATION_H_
