// SPDX-License-Identifier: BSD-3-Clause
#include "retriangulation.h"

#include "rise/core/parallel.h"
#include "rise/core/triangulation.h"
#include "rise/solve/refine_alone.h"

namespace rise::internal {

int Retriangulator::Run(const SfmOptions& options, Scene* scene) {
  const SfmOptions& o = options;
  IncrementalSolver& solver = scene->solver;
  const std::vector<View>& views = scene->views;
  const std::vector<Point>& points = scene->points;
  const Problem& problem = solver.problem();
  for (size_t v = 0; v < views.size(); ++v) {
    if (views[v].registered) scene->RaysOf(static_cast<int>(v));  // fill the cache: the pass below only reads it.
  }
  std::vector<int> candidates;
  for (size_t i = 0; i < points.size(); ++i) {
    const Point& p = points[i];
    bool visit = retriangulated_through_ < 0 || solver.last_moved(p.var) > retriangulated_through_;
    for (const FeatureRef& f : p.observations) {
      visit = visit || solver.last_moved(views[f.image].pose_var) > retriangulated_through_;
    }
    if (!visit) continue;
    double objective = 0.0;
    for (int f : problem.factors_of(p.var)) objective += solver.factor_objective(f);
    const double count = static_cast<double>(problem.factors_of(p.var).size());
    if (count > 0.0 && objective > o.retriangulate_min_objective * count) candidates.push_back(static_cast<int>(i));
  }
  // One snapshot for every thread: each writes only its own point's slots.
  snapshot_.assign(problem.parameters().begin(), problem.parameters().end());
  std::vector<char> move(candidates.size(), 0);
  ParallelFor(static_cast<int>(candidates.size()), o.incremental.num_threads, [&](int begin, int end, int) {
    std::vector<const double*> poses;
    std::vector<Eigen::Vector2d> rays;
    for (int c = begin; c < end; ++c) {
      const Point& p = points[candidates[c]];
      poses.clear(), rays.clear();
      for (const FeatureRef& f : p.observations) {
        poses.push_back(scene->PoseOf(f.image));
        rays.push_back(views[f.image].rays[f.feature]);
      }
      Eigen::Vector3d X;
      move[c] = TriangulateLinear(poses, rays, &X) &&
                ProposeMove(problem, p.var, X.data(), &snapshot_, o.retriangulate_min_gain);
    }
  });
  int moved = 0;
  for (size_t c = 0; c < candidates.size(); ++c) {
    if (!move[c]) continue;
    const int var = points[candidates[c]].var;
    solver.SetValues(var, snapshot_.data() + problem.parameter_offset(var));
    ++moved;
  }
  retriangulated_through_ = static_cast<int>(solver.updates().size());
  return moved;
}

}  // namespace rise::internal
