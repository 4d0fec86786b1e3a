// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_SRC_ONLINE_FEED_RUN_H_
#define RISE_SRC_ONLINE_FEED_RUN_H_

// What every online feed shares (feeds.cc): the step it records per item,
// the pass that runs before a step (BAL's re-triangulation), and the final
// relinearizations. Each feed (posegraph_feed.cc, bal_feed.cc) stages its
// items into an IncrementalSolver and calls these.
#include <functional>

#include "rise/online/feeds.h"
#include "rise/solve/incremental.h"

namespace rise::internal {

// What the pass before a step did: points visited and moved, its time.
struct Prepared {
  int moved = 0;
  int visited = 0;
  double time_s = 0.0;
  double register_time_s = 0.0;  // staging the item (registration against the estimate), timed by the caller.
};

// Runs just before a step; returns the points it visited and moved.
using PrepareStep = std::function<Prepared()>;

// A run that did nothing because the options are invalid: failed, saying why.
bool InvalidOptions(const OnlineRunOptions& options, OnlineRun* run);

// Runs `prepare` (if any) and times it.
Prepared RunPrepare(const PrepareStep& prepare);

// One update (or a full relinearization) of `solver` for `item`, recorded in
// run->steps with what `prepared` did before it, and reported to progress.
FeedStep RecordStep(IncrementalSolver* solver, int item, const OnlineRunOptions& options, OnlineRun* run,
                    bool relinearize, const Prepared& prepared = Prepared());

// The final relinearizations (batch dog-leg rounds with `prepare` between
// them, or relinearizations until converged) and run's summary and
// objective. `prepared`: the prepare step already run for them (e.g. before
// leftovers were staged); otherwise it runs here.
void Finish(IncrementalSolver* solver, const OnlineRunOptions& options, OnlineRun* run,
            const PrepareStep& prepare = nullptr, const Prepared* prepared = nullptr);

}  // namespace rise::internal

#endif  // RISE_SRC_ONLINE_FEED_RUN_H_
