// SPDX-License-Identifier: BSD-3-Clause
// The BAL feed: camera by camera, each registered against the points already
// estimated and its new points triangulated, with re-triangulation before
// every step (feed_run.h's prepare pass).
#include <algorithm>
#include <cmath>
#include <map>
#include <utility>

#include <Eigen/Dense>

#include "feed_run.h"
#include "rise/core/check.h"
#include "rise/core/parallel.h"
#include "rise/core/timer.h"
#include "rise/core/triangulation.h"
#include "rise/model/bal_reprojection_factor.h"
#include "rise/online/feeds.h"
#include "rise/solve/refine_alone.h"

namespace rise {
namespace {

using internal::Finish;
using internal::InvalidOptions;
using internal::Prepared;
using internal::PrepareStep;
using internal::RecordStep;
using internal::RunPrepare;

// Linear triangulation from BAL observations under `cameras`: each pixel is
// undistorted to its ray p (fixed point of u / f = (1 + k1 r^2 + k2 r^4) p);
// BAL's cameras look down -z, so P.xy = -p P.z. False when the rays do not
// determine X (parallel, or a camera with f <= 0).
bool TriangulateBal(const std::vector<const double*>& cameras, const std::vector<Eigen::Vector2d>& pixels,
                    Eigen::Vector3d* X) {
  std::vector<Eigen::Vector2d> rays;
  rays.reserve(cameras.size());
  for (size_t i = 0; i < cameras.size(); ++i) {
    const double* c = cameras[i];
    const double f = c[6], k1 = c[7], k2 = c[8];
    if (!(f > 0.0) || !std::isfinite(f)) return false;
    const Eigen::Vector2d q = pixels[i] / f;
    Eigen::Vector2d p = q;
    for (int it = 0; it < 20; ++it) {
      const double r2 = p.squaredNorm();
      p = q / (1.0 + k1 * r2 + k2 * r2 * r2);
    }
    rays.push_back(-p);
  }
  return TriangulateLinear(cameras, rays, X);  // a BAL camera starts with its pose (w, t).
}

}  // namespace

OnlineRun SolveBalOnline(const BalProblem& bal, const OnlineRunOptions& options, BalProblem* estimate) {
  OnlineRun run;
  if (InvalidOptions(options, &run)) return run;
  IncrementalSolver solver(options.incremental);
  const int num_cameras = bal.num_cameras(), num_points = bal.num_points();
  std::vector<std::vector<int>> obs_of_camera(num_cameras), obs_of_point(num_points);
  for (int o = 0; o < bal.num_observations(); ++o) {
    const BalObservation& ob = bal.observations[o];
    RISE_CHECK(ob.camera >= 0 && ob.camera < num_cameras && ob.point >= 0 && ob.point < num_points);
    obs_of_camera[ob.camera].push_back(o);
    obs_of_point[ob.point].push_back(o);
  }
  std::vector<int> camera_id(num_cameras, -1), point_id(num_points, -1);
  std::vector<char> camera_added(num_cameras, 0), camera_done(num_cameras, 0);
  std::vector<int> seen_by(num_points, 0);       // added cameras that observe the point.
  std::vector<int> added_points_seen(num_cameras, 0), half_points_seen(num_cameras, 0);

  // A parameter snapshot reused by every pass (no allocation per camera).
  std::vector<double> snapshot;
  auto add_factor = [&](int o) {
    const BalObservation& ob = bal.observations[o];
    return solver.AddFactor(std::make_unique<BalReprojectionFactor>(camera_id[ob.camera], point_id[ob.point],
                                                                    Eigen::Vector2d(ob.x, ob.y), 1.0),
                            options.kernel);
  };
  // Registrations and re-triangulations are starting values for the next
  // step over every factor: refined to Ceres' default function tolerance,
  // not to rounding (late ladybug-73 cameras spent half of their 20
  // iterations on the sixth digit), on IRLS's model, which does not
  // overpromise where a camera starts far from its minimum.
  RefineAloneOptions start;
  start.function_tolerance = 1e-6;
  start.robustification = Robustification::kIrls;
  // options.register_cameras: a staged variable's initial value refined alone
  // over `factors` (a new camera against the points already estimated).
  auto refine_staged = [&](int v, const std::vector<int>& factors) {
    std::vector<double>& params = snapshot;
    params.assign(solver.problem().parameters().begin(), solver.problem().parameters().end());
    const double before = VariableObjective(solver.problem(), v, params.data(), &factors);
    if (!std::isfinite(before)) return;
    RefineVariableAlone(solver.problem(), v, before, &params, &factors, start);
    std::copy_n(params.data() + solver.problem().parameter_offset(v), solver.problem().dim(v),
                solver.mutable_problem()->mutable_values(v));
  };
  // Point p's linear triangulation from the added cameras at `params` (a
  // full snapshot); false with fewer than two of them. `cams` and `pixels`
  // are the calling thread's scratch.
  auto triangulate_from_added = [&](int p, const std::vector<double>& params, std::vector<const double*>* cams,
                                    std::vector<Eigen::Vector2d>* pixels, Eigen::Vector3d* X) {
    cams->clear(), pixels->clear();
    for (int o : obs_of_point[p]) {
      const BalObservation& ob = bal.observations[o];
      if (!camera_added[ob.camera]) continue;
      cams->push_back(params.data() + solver.problem().parameter_offset(camera_id[ob.camera]));
      pixels->emplace_back(ob.x, ob.y);
    }
    return cams->size() >= 2 && TriangulateBal(*cams, *pixels, X);
  };
  // New points' initial values: their file values, or (register_cameras)
  // their refined triangulation from the added cameras where that fits them
  // better. One snapshot for every thread: each writes only its own slots.
  auto initialize_points = [&](const std::vector<int>& fresh) {
    if (fresh.empty()) return;
    std::vector<double>& params = snapshot;
    params.assign(solver.problem().parameters().begin(), solver.problem().parameters().end());
    const Problem& problem = solver.problem();
    std::vector<char> better(fresh.size(), 0);
    ParallelFor(static_cast<int>(fresh.size()), options.incremental.num_threads, [&](int begin, int end, int) {
      std::vector<const double*> cams;
      std::vector<Eigen::Vector2d> pixels;
      for (int i = begin; i < end; ++i) {
        const int p = fresh[i];
        Eigen::Vector3d X;
        better[i] = triangulate_from_added(p, params, &cams, &pixels, &X) &&
                    ProposeMove(problem, point_id[p], X.data(), &params, 0.0, /*refine=*/false);
      }
    });
    for (size_t i = 0; i < fresh.size(); ++i) {
      if (!better[i]) continue;
      const int v = point_id[fresh[i]];
      std::copy_n(params.data() + problem.parameter_offset(v), 3, solver.mutable_problem()->mutable_values(v));
    }
  };
  // Adds camera c (and every point that now has two added cameras).
  auto add_camera = [&](int c) {
    camera_added[c] = 1;
    camera_done[c] = 1;
    camera_id[c] = solver.AddVariable(Manifold::kBalCamera, VariableRole::kCamera, bal.camera(c), 9);
    const bool constant = std::find(options.constant_cameras.begin(), options.constant_cameras.end(), c) !=
                          options.constant_cameras.end();
    if (constant) solver.SetConstant(camera_id[c], true);
    // Observations of points already estimated first: the camera registers
    // against them before its new points are triangulated.
    std::vector<int> known;
    for (int o : obs_of_camera[c]) {
      const int p = bal.observations[o].point;
      ++seen_by[p];
      if (point_id[p] >= 0) known.push_back(add_factor(o));
    }
    if (options.register_cameras && !constant && known.size() >= 6) {
      // A few hundred points pin a camera as well as thousands do for a
      // starting value (the step refines it over all of them).
      constexpr size_t kResectionPoints = 300;
      if (known.size() > kResectionPoints) {
        std::vector<int> sample;
        for (size_t i = 0; i < kResectionPoints; ++i) sample.push_back(known[i * known.size() / kResectionPoints]);
        known.swap(sample);
      }
      refine_staged(camera_id[c], known);
    }
    std::vector<int> fresh;
    for (int o : obs_of_camera[c]) {
      const int p = bal.observations[o].point;
      if (point_id[p] >= 0) continue;
      if (seen_by[p] >= 2) {
        point_id[p] = solver.AddVariable(Manifold::kEuclidean, VariableRole::kPoint, bal.point(p), 3);
        for (int q : obs_of_point[p]) {
          const int cam = bal.observations[q].camera;
          if (camera_added[cam]) add_factor(q);
          else ++added_points_seen[cam], --half_points_seen[cam];
        }
        fresh.push_back(p);
      } else {
        for (int q : obs_of_point[p]) {
          const int cam = bal.observations[q].camera;
          if (!camera_added[cam]) ++half_points_seen[cam];
        }
      }
    }
    if (options.register_cameras) initialize_points(fresh);
  };

  // Re-triangulation (options.retriangulate): every estimated point that
  // moved, or one of whose cameras moved, since the last pass is moved to its
  // refined triangulation when that beats its current objective.
  int through = -1;  // updates done at the last pass (-1: none yet).
  std::vector<char> visit(num_points, 0);
  // A point whose triangulation lost keeps its objective and observation
  // count of then: until either changes by more than kRetryChange, its
  // cameras and it are where they were, and so would the triangulation be.
  // Late ladybug-73 updates had some 300 such points after every step, of
  // which 0-12 moved.
  constexpr double kRetryChange = 0.1;
  std::vector<double> lost_at(num_points, -1.0);
  std::vector<int> lost_count(num_points, 0);
  std::vector<double> candidate_objective;
  const PrepareStep retriangulate = [&]() {
    Prepared out;
    const Problem& problem = solver.problem();
    // One snapshot for every thread: each writes only its own point's slots.
    std::vector<double>& params = snapshot;
    params.assign(problem.parameters().begin(), problem.parameters().end());
    std::fill(visit.begin(), visit.end(), 0);
    for (int c = 0; c < num_cameras; ++c) {
      if (camera_id[c] < 0 || !camera_added[c] || (through >= 0 && solver.last_moved(camera_id[c]) <= through)) continue;
      for (int o : obs_of_camera[c]) visit[bal.observations[o].point] = 1;
    }
    std::vector<int> candidates;
    candidate_objective.clear();
    for (int p = 0; p < num_points; ++p) {
      const int v = point_id[p];
      if (v < 0) continue;  // prepare runs before new variables are staged.
      if (!visit[p] && through >= 0 && solver.last_moved(v) <= through) continue;
      ++out.visited;
      double objective = 0.0;
      for (int f : problem.factors_of(v)) objective += solver.factor_objective(f);
      const int count = static_cast<int>(problem.factors_of(v).size());
      if (count == 0 || !(objective > options.retriangulate_min_objective * count)) continue;
      if (count == lost_count[p] && std::abs(objective - lost_at[p]) <= kRetryChange * lost_at[p]) continue;
      candidates.push_back(p);
      candidate_objective.push_back(objective);
    }
    std::vector<char> move(candidates.size(), 0);
    ParallelFor(static_cast<int>(candidates.size()), options.incremental.num_threads, [&](int begin, int end, int) {
      std::vector<const double*> cams;
      std::vector<Eigen::Vector2d> pixels;
      for (int i = begin; i < end; ++i) {
        const int p = candidates[i];
        Eigen::Vector3d X;
        move[i] = triangulate_from_added(p, params, &cams, &pixels, &X) &&
                  ProposeMove(problem, point_id[p], X.data(), &params, options.retriangulate_min_gain, true,
                              start);
      }
    });
    for (size_t i = 0; i < candidates.size(); ++i) {
      const int p = candidates[i];
      lost_at[p] = move[i] ? -1.0 : candidate_objective[i];
      lost_count[p] = move[i] ? 0 : static_cast<int>(problem.factors_of(point_id[p]).size());
      if (!move[i]) continue;
      const int v = point_id[p];
      solver.SetValues(v, params.data() + problem.parameter_offset(v));
      ++out.moved;
    }
    through = static_cast<int>(solver.updates().size());
    return out;
  };
  const PrepareStep prepare = options.retriangulate ? retriangulate : PrepareStep();

  // The first pair: most points in common.
  std::map<std::pair<int, int>, int> pair_count;
  for (int p = 0; p < num_points; ++p) {
    std::vector<int> cams;
    for (int o : obs_of_point[p]) cams.push_back(bal.observations[o].camera);
    std::sort(cams.begin(), cams.end());
    cams.erase(std::unique(cams.begin(), cams.end()), cams.end());
    for (size_t a = 0; a < cams.size(); ++a) {
      for (size_t b = a + 1; b < cams.size(); ++b) ++pair_count[{cams[a], cams[b]}];
    }
  }
  std::pair<int, int> first{-1, -1};
  int best = 0;
  for (const auto& [pair, count] : pair_count) {
    if (count > best) best = count, first = pair;
  }
  if (first.first >= 0) {
    add_camera(first.first);
    add_camera(first.second);
    if (!RecordStep(&solver, first.second, options, &run, false).update.failed) {
      for (;;) {
        int next = -1;
        std::pair<int, int> score{0, 0};
        for (int c = 0; c < num_cameras; ++c) {
          if (camera_done[c]) continue;
          const std::pair<int, int> s{added_points_seen[c], half_points_seen[c]};
          if (s > score) score = s, next = c;
        }
        if (next < 0) break;  // the rest can never connect to what is added.
        // Before the new camera is staged: its points' rays would otherwise
        // come from its initial value, not an estimate.
        Prepared prepared = RunPrepare(prepare);
        Timer t_register;
        add_camera(next);
        prepared.register_time_s = t_register.ElapsedSeconds();
        if (RecordStep(&solver, next, options, &run, false, prepared).update.failed) break;
      }
    }
  }
  // What never entered (points seen by one added camera, cameras that see no
  // added point) joins the final relinearizations, so that the result covers
  // every observation, as a batch solve does.
  Prepared before_final;
  bool prepared_final = false;
  if (options.final_relinearizations > 0 && !solver.failed()) {
    before_final = RunPrepare(prepare);
    prepared_final = true;
    bool staged = false;
    for (int c = 0; c < num_cameras; ++c) {
      if (!camera_added[c]) add_camera(c), staged = true;
    }
    for (int p = 0; p < num_points; ++p) {
      if (point_id[p] >= 0 || obs_of_point[p].empty()) continue;
      point_id[p] = solver.AddVariable(Manifold::kEuclidean, VariableRole::kPoint, bal.point(p), 3);
      for (int q : obs_of_point[p]) add_factor(q);
      staged = true;
    }
    // The batch refinement takes staged variables in directly; RISE's own
    // final steps take them with one relinearization step.
    if (staged && options.final_refinement == FinalRefinement::kRelinearizations) {
      RecordStep(&solver, -1, options, &run, true, before_final);
      prepared_final = false;
    }
  }
  Finish(&solver, options, &run, prepare, prepared_final ? &before_final : nullptr);
  run.factors = solver.problem().num_factors();
  if (estimate != nullptr) {
    *estimate = bal;
    for (int c = 0; c < num_cameras; ++c) {
      if (camera_id[c] >= 0) std::copy_n(solver.problem().values(camera_id[c]), 9, estimate->camera(c));
    }
    for (int p = 0; p < num_points; ++p) {
      if (point_id[p] >= 0) std::copy_n(solver.problem().values(point_id[p]), 3, estimate->point(p));
    }
  }
  return run;
}

}  // namespace rise
