// SPDX-License-Identifier: BSD-3-Clause
// Uses an installed rise: a small synthetic BAL scene refined by dog-leg.
// Exits 0 iff the solve is usable and lowers a finite cost.
#include <cmath>
#include <cstdio>

#include "rise/io/bal.h"
#include "rise/io/synthetic_bal.h"
#include "rise/model/problem.h"
#include "rise/model/robust_kernel.h"
#include "rise/solve/batch_solvers.h"

int main() {
  rise::SyntheticBalOptions options;
  options.num_cameras = 5;
  options.num_points = 80;
  options.seed = 3;
  if (rise::Status s = options.Validate(); !s.ok()) {
    std::fprintf(stderr, "consumer: %s\n", s.message().c_str());
    return 1;
  }
  const rise::SyntheticBal scene = rise::MakeSyntheticBal(options);

  rise::RobustKernel kernel;
  kernel.type = rise::LossType::kHuber;
  kernel.scale = 2.0;
  rise::Problem problem;
  const rise::BalProblemIds ids = rise::AddBalToProblem(scene.problem, kernel, &problem);
  if (ids.cameras.size() != static_cast<size_t>(scene.problem.num_cameras()) ||
      ids.points.size() != static_cast<size_t>(scene.problem.num_points())) {
    std::fprintf(stderr, "consumer: AddBalToProblem added the wrong number of variables\n");
    return 1;
  }

  rise::DogLegOptions dogleg;
  dogleg.settings.num_threads = 1;
  const rise::Summary summary = rise::SolveDogLeg(dogleg, &problem);
  std::printf("consumer: %s\n", summary.BriefReport().c_str());

  rise::BalProblem refined = scene.problem;
  rise::CopyEstimateToBal(problem, ids, &refined);
  const bool usable = summary.IsSolutionUsable() && std::isfinite(summary.initial_cost) &&
                      std::isfinite(summary.final_cost) && summary.final_cost <= summary.initial_cost &&
                      summary.iterations >= 1;
  return usable ? 0 : 1;
}
