// SPDX-License-Identifier: BSD-3-Clause
#include "rise/online/feeds.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>
#include <limits>
#include <map>
#include <string>
#include <utility>

#include <Eigen/Dense>

#include "rise/core/check.h"
#include "rise/core/parallel.h"
#include "rise/core/se3.h"
#include "rise/core/so3.h"
#include "rise/core/timer.h"
#include "rise/core/triangulation.h"
#include "rise/model/bal_reprojection_factor.h"
#include "rise/model/euler_pose_factors.h"
#include "rise/model/se3_factors.h"
#include "rise/solve/batch_solvers.h"
#include "rise/solve/refine_alone.h"

namespace rise {
namespace {

struct Prepared {
  int moved = 0;
  int visited = 0;
  double time_s = 0.0;
  double register_time_s = 0.0;  // staging the item (registration against the estimate), timed by the caller.
};

// Runs just before a step; returns the points it visited and moved.
using PrepareStep = std::function<Prepared()>;

// A run that did nothing because the options are invalid: failed, saying why.
bool InvalidOptions(const OnlineRunOptions& options, OnlineRun* run) {
  const Status s = options.Validate();
  if (s.ok()) return false;
  run->failed = true;
  run->summary.termination = TerminationType::kFailure;
  run->summary.message = "invalid options: " + s.message();
  run->objective = std::numeric_limits<double>::quiet_NaN();
  return true;
}

Prepared RunPrepare(const PrepareStep& prepare) {
  if (!prepare) return Prepared();
  Timer timer;
  Prepared out = prepare();
  out.time_s = timer.ElapsedSeconds();
  return out;
}

FeedStep RecordStep(IncrementalSolver* solver, int item, const OnlineRunOptions& options, OnlineRun* run,
                    bool relinearize, const Prepared& prepared = Prepared()) {
  FeedStep step;
  step.retriangulated = prepared.moved;
  step.retriangulation_visited = prepared.visited;
  step.retriangulate_time_s = prepared.time_s;
  step.register_time_s = prepared.register_time_s;
  step.step = static_cast<int>(run->steps.size()) + 1;
  step.item = item;
  step.update = relinearize ? solver->Relinearize() : solver->Update();
  step.new_variables = step.update.new_variables;
  step.new_factors = step.update.new_factors;
  run->steps.push_back(step);
  if (options.progress) options.progress(step);
  return step;
}

// The final relinearizations. `prepared`: the prepare step already run for
// them (e.g. before leftovers were staged); otherwise it runs here.
void FinishRun(IncrementalSolver* solver, const OnlineRunOptions& options, OnlineRun* run, const PrepareStep& prepare,
               const Prepared* prepared) {
  // Nothing entered and nothing staged (e.g. no observations): nothing to
  // polish. Leftovers staged for the batch rounds still count.
  const bool staged = solver->problem().num_factors() > 0 &&
                      options.final_refinement == FinalRefinement::kBatchDogLeg && options.final_relinearizations > 0;
  if (run->steps.empty() && !staged) {
    run->summary = solver->summary();
    run->objective = solver->objective();
    return;
  }
  if (options.final_refinement == FinalRefinement::kBatchDogLeg) {
    run->summary = solver->summary();
    if (options.final_relinearizations > 0 && !solver->failed()) {
      Prepared pending = prepared != nullptr ? *prepared : RunPrepare(prepare);
      DogLegOptions d;
      d.settings.num_threads = options.incremental.num_threads;
      d.settings.stop.max_iterations = options.final_relinearizations;
      d.settings.stop.function_tolerance = options.final_tolerance;
      if (options.final_regularization >= 0.0) d.settings.regularization = options.final_regularization;
      const RefinementRounds rounds = RefineInRounds(
          solver, d, options.final_round_iterations,
          prepare ? std::function<int()>([&] {
            pending = RunPrepare(prepare);
            return pending.moved;
          })
                  : std::function<int()>(),
          [&](const UpdateSummary& u) {
            FeedStep step;
            step.step = static_cast<int>(run->steps.size()) + 1;
            step.item = -1;
            step.retriangulated = pending.moved;
            step.retriangulation_visited = pending.visited;
            step.retriangulate_time_s = pending.time_s;
            pending = Prepared();
            step.update = u;
            step.new_variables = u.new_variables;
            step.new_factors = u.new_factors;
            run->steps.push_back(step);
            if (options.progress) options.progress(step);
          });
      if (pending.time_s > 0.0 && !run->steps.empty()) {
        // The pass after the last round, which found nothing left to move.
        run->steps.back().retriangulation_visited += pending.visited;
        run->steps.back().retriangulate_time_s += pending.time_s;
      }
      run->summary = solver->summary();
      if (rounds.converged) {
        run->summary.termination = TerminationType::kConverged;
        run->summary.message += " (converged after " + std::to_string(rounds.rounds) + " rounds)";
      } else if (rounds.last.termination == TerminationType::kFailure) {
        run->summary.warnings.push_back("final batch dog-leg failed (" + rounds.last.message +
                                        "); the online estimate is kept");
      }
    }
    run->failed = solver->failed();
    run->objective = solver->objective();
    return;
  }
  if (options.final_regularization >= 0.0) solver->set_regularization(options.final_regularization);
  const bool converged =
      RelinearizeUntilConverged(solver, options.final_relinearizations, options.final_tolerance, [&] {
        return RecordStep(solver, -1, options, run, true, RunPrepare(prepare)).update;
      });
  run->summary = solver->summary();
  if (converged) {
    run->summary.termination = TerminationType::kConverged;
    run->summary.message += "; final relinearizations converged (relative decrease < " +
                            std::to_string(options.final_tolerance) + ")";
  }
  run->failed = solver->failed();
  run->objective = solver->objective();
}

void Finish(IncrementalSolver* solver, const OnlineRunOptions& options, OnlineRun* run,
            const PrepareStep& prepare = nullptr, const Prepared* prepared = nullptr) {
  FinishRun(solver, options, run, prepare, prepared);
  // An online run has no convergence test of its own, so it ends in
  // no_convergence, also when it fits the data exactly (a graph solved to
  // 1e-29). An exact fit is a test that holds: at most 1e-16 per residual row
  // (whitened residuals of 1e-8), the floor of the model test as well.
  if (run->failed || run->summary.termination != TerminationType::kNoConvergence) return;
  long long rows = 0;
  const Problem& problem = solver->problem();
  for (int f = 0; f < problem.num_factors(); ++f) rows += problem.factor(f).residual_dim();
  if (rows > 0 && run->objective <= 1e-16 * static_cast<double>(rows)) {
    run->summary.termination = TerminationType::kConverged;
    char buf[96];
    std::snprintf(buf, sizeof(buf), "; converged: exact fit (S = %.3g over %lld residual rows)", run->objective, rows);
    run->summary.message += buf;
  }
}

// P^T S P with P mapping (x, y, z, yaw, pitch, roll) to rise's (phi_x, phi_y,
// phi_z, t): an error e in Euler order is P e in rise order, so S P e is the
// same whitened residual to first order; P^T on the left keeps an upper
// triangular S's block structure in the new order.
Matrix6d EulerOrderSqrtInformation(const Matrix6d& s) {
  // rise component k is Euler component kFromEuler[k].
  constexpr int kFromEuler[6] = {5, 4, 3, 0, 1, 2};
  Matrix6d out;
  for (int a = 0; a < 6; ++a) {
    for (int b = 0; b < 6; ++b) out(kFromEuler[a], kFromEuler[b]) = s(a, b);
  }
  return out;
}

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

OnlineRun SolvePoseGraphOnline(const PoseGraph& graph, const OnlineRunOptions& options,
                               std::vector<std::array<double, 6>>* poses_out) {
  OnlineRun run;
  if (InvalidOptions(options, &run)) return run;
  IncrementalSolver solver(options.incremental);
  const int n = graph.num_poses();
  std::vector<std::vector<int>> edges_ending_at(n);
  for (int e = 0; e < graph.num_edges(); ++e) {
    const PoseGraph::Edge& edge = graph.edges[e];
    RISE_CHECK(edge.i >= 0 && edge.i < n && edge.j >= 0 && edge.j < n && edge.i != edge.j);
    edges_ending_at[std::max(edge.i, edge.j)].push_back(e);
  }
  const bool euler = options.pose_parametrization == PoseParametrization::kEuler;
  // One gauge per part of the graph: each part's first pose is held constant.
  std::vector<bool> anchor(n, false);
  for (const std::vector<int>& part : PoseGraphComponents(graph)) anchor[part.front()] = true;
  std::vector<int> ids(n, -1);
  for (int k = 0; k < n; ++k) {
    Vector6d init = Eigen::Map<const Vector6d>(graph.poses[k].data());
    if (k > 0) {
      Vector6d previous = Eigen::Map<const Vector6d>(solver.problem().values(ids[k - 1]));
      if (euler) previous = Se3FromEulerPose(previous);
      for (int e : edges_ending_at[k]) {
        const PoseGraph::Edge& edge = graph.edges[e];
        const Vector6d z = Eigen::Map<const Vector6d>(edge.measurement.data());
        if (edge.i == k - 1 && edge.j == k) {
          init = Se3Compose(previous, z);
          break;
        }
        if (edge.i == k && edge.j == k - 1) {
          init = Se3Compose(previous, Se3Inverse(z));
          break;
        }
      }
    }
    if (euler) {
      init = EulerPoseFromSe3(init);
      ids[k] = solver.AddVariable(Manifold::kEuclidean, VariableRole::kPose, init.data(), 6);
    } else {
      ids[k] = solver.AddVariable(Manifold::kSe3, VariableRole::kPose, init.data(), 6);
    }
    if (anchor[k]) solver.SetConstant(ids[k], true);
    for (int e : edges_ending_at[k]) {
      const PoseGraph::Edge& edge = graph.edges[e];
      const Vector6d z = Eigen::Map<const Vector6d>(edge.measurement.data());
      if (euler) {
        solver.AddFactor(std::make_unique<EulerPose3BetweenFactor>(ids[edge.i], ids[edge.j], EulerPoseFromSe3(z),
                                                                   EulerOrderSqrtInformation(edge.sqrt_information)),
                         options.kernel);
      } else {
        solver.AddFactor(std::make_unique<Se3BetweenFactor>(ids[edge.i], ids[edge.j], z, edge.sqrt_information),
                         options.kernel);
      }
    }
    if (RecordStep(&solver, k, options, &run, false).update.failed) break;
  }
  Finish(&solver, options, &run);
  run.factors = solver.problem().num_factors();
  if (poses_out != nullptr) {
    *poses_out = graph.poses;
    for (int k = 0; k < n; ++k) {
      if (ids[k] < 0) continue;
      Vector6d pose = Eigen::Map<const Vector6d>(solver.problem().values(ids[k]));
      if (euler) pose = Se3FromEulerPose(pose);
      std::copy(pose.data(), pose.data() + 6, (*poses_out)[k].begin());
    }
  }
  return run;
}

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
  // iterations on the sixth digit).
  constexpr double kStartTolerance = 1e-6;
  // options.register_cameras: a staged variable's initial value refined alone
  // over `factors` (a new camera against the points already estimated).
  auto refine_staged = [&](int v, const std::vector<int>& factors) {
    std::vector<double>& params = snapshot;
    params.assign(solver.problem().parameters().begin(), solver.problem().parameters().end());
    const double before = VariableObjective(solver.problem(), v, params.data(), &factors);
    if (!std::isfinite(before)) return;
    RefineVariableAlone(solver.problem(), v, before, &params, &factors, kStartTolerance);
    std::copy_n(params.data() + solver.problem().parameter_offset(v), solver.problem().dim(v),
                solver.mutable_problem()->mutable_values(v));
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
        cams.clear(), pixels.clear();
        for (int o : obs_of_point[p]) {
          const BalObservation& ob = bal.observations[o];
          if (!camera_added[ob.camera]) continue;
          cams.push_back(params.data() + problem.parameter_offset(camera_id[ob.camera]));
          pixels.emplace_back(ob.x, ob.y);
        }
        Eigen::Vector3d X;
        better[i] = cams.size() >= 2 && TriangulateBal(cams, pixels, &X) &&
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
        cams.clear(), pixels.clear();
        for (int o : obs_of_point[p]) {
          const BalObservation& ob = bal.observations[o];
          if (!camera_added[ob.camera]) continue;
          cams.push_back(problem.values(camera_id[ob.camera]));
          pixels.emplace_back(ob.x, ob.y);
        }
        Eigen::Vector3d X;
        move[i] = cams.size() >= 2 && TriangulateBal(cams, pixels, &X) &&
                  ProposeMove(problem, point_id[p], X.data(), &params, options.retriangulate_min_gain, true,
                              kStartTolerance);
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

Status OnlineRunOptions::Validate() const {
  if (Status s = incremental.Validate(); !s.ok()) return s;
  if (Status s = kernel.Validate(); !s.ok()) return s;
  const auto bad = [](const std::string& field, double value, const char* expected) {
    return Status::InvalidArgument("OnlineRunOptions::" + field + " = " + std::to_string(value) + ": " + expected);
  };
  if (final_relinearizations < 0) return bad("final_relinearizations", final_relinearizations, "must be >= 0");
  if (!(final_tolerance >= 0.0) || !std::isfinite(final_tolerance)) {
    return bad("final_tolerance", final_tolerance, "must be finite and >= 0");
  }
  if (final_round_iterations < 1) return bad("final_round_iterations", final_round_iterations, "must be >= 1");
  // < 0 keeps incremental.regularization; otherwise the same range it has.
  if (!std::isfinite(final_regularization) || final_regularization >= 1.0) {
    return bad("final_regularization", final_regularization, "must be < 1 (negative: keep incremental.regularization)");
  }
  if (!(retriangulate_min_gain >= 0.0) || !std::isfinite(retriangulate_min_gain)) {
    return bad("retriangulate_min_gain", retriangulate_min_gain, "must be finite and >= 0");
  }
  if (!(retriangulate_min_objective >= 0.0) || !std::isfinite(retriangulate_min_objective)) {
    return bad("retriangulate_min_objective", retriangulate_min_objective, "must be finite and >= 0");
  }
  return Status::Ok();
}

OnlineRunOptions OnlineRunOptions::PoseGraph() {
  OnlineRunOptions o;
  o.incremental = IncrementalOptions::PoseGraph();
  o.kernel = RobustKernel();
  o.final_relinearizations = 0;
  o.final_refinement = FinalRefinement::kRelinearizations;
  o.final_regularization = -1.0;
  o.retriangulate = false;
  o.retriangulate_min_gain = 0.0;
  o.retriangulate_min_objective = 0.0;
  o.register_cameras = false;
  return o;
}

Result<PoseParametrization> ParsePoseParametrization(const std::string& name) {
  if (name == "se3") return PoseParametrization::kSe3;
  if (name == "euler") return PoseParametrization::kEuler;
  return Status::InvalidArgument("unknown parametrization '" + name + "': expected se3 or euler");
}

const char* PoseParametrizationName(PoseParametrization p) {
  return p == PoseParametrization::kSe3 ? "se3" : "euler";
}

}  // namespace rise
