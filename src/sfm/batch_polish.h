// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_SRC_SFM_BATCH_POLISH_H_
#define RISE_SRC_SFM_BATCH_POLISH_H_

#include "rise/model/robust_kernel.h"
#include "rise/sfm/incremental_sfm.h"
#include "rise/solve/summary.h"

namespace rise::internal {

// SfmOptions::final_batch: batch dog-leg (default options) over the
// reconstruction's filtered observations, in a Problem of its own: the
// intrinsics held, the first registered pose the gauge. Where the solution
// is usable, *rec takes its poses and points and every observation's error
// is measured again (-1 behind the camera); otherwise *rec is unchanged.
// Returns the batch summary.
Summary PolishReconstruction(const RobustKernel& kernel, SfmReconstruction* rec);

}  // namespace rise::internal

#endif  // RISE_SRC_SFM_BATCH_POLISH_H_
