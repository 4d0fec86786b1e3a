// SPDX-License-Identifier: BSD-3-Clause
// RISE vs iSAM on one online feed, in one process: per-update time as the
// problem grows, the total-time ratio, and what re-solving in batch at the
// same sizes would cost instead (docs/benchmarks.md).
#include <malloc.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "rise/core/statistics.h"
#include "rise/core/timer.h"
#include "rise/io/bal.h"
#include "rise/io/pose_graph.h"
#include "rise/model/se3_factors.h"
#include "rise/online/feeds.h"
#include "rise/solve/batch_solvers.h"

namespace rise {
namespace {

struct Window {
  int updates = 0, relinearizations = 0;
  double relinearize_time = 0.0, max_time = 0.0;
  std::vector<double> givens_times;  // updates between relinearizations.
  long long rows_rotated = 0, rows_solved = 0, factors_evaluated = 0;
  int gauss_newton = 0;  // updates whose step was h_gn (the others move every variable).
  double givens = 0.0, solve = 0.0, evaluate = 0.0, linearize = 0.0;  // summed over Givens updates.
};

// Per window: the updates between relinearizations (median, 95th percentile,
// and what each touched on average), and the relinearizations apart.
void PrintWindows(const char* name, const OnlineRun& run, int width) {
  std::vector<Window> windows;
  for (const FeedStep& s : run.steps) {
    const size_t w = static_cast<size_t>((s.step - 1) / width);
    if (windows.size() <= w) windows.resize(w + 1);
    Window& win = windows[w];
    ++win.updates;
    win.max_time = std::max(win.max_time, s.update.time_s);
    if (s.update.relinearized) {
      ++win.relinearizations, win.relinearize_time += s.update.time_s;
      continue;
    }
    win.givens_times.push_back(s.update.time_s);
    win.rows_rotated += s.update.rows_touched;
    win.rows_solved += s.update.rows_solved;
    win.factors_evaluated += s.update.factors_evaluated;
    win.gauss_newton += s.update.step_kind == StepKind::kGaussNewton ? 1 : 0;
    win.givens += s.update.factor_time_s;
    win.solve += s.update.solve_time_s;
    win.evaluate += s.update.evaluate_time_s;
    win.linearize += s.update.linearize_time_s;
  }
  std::printf("\n%s: per-update wall time by window of %d updates (Givens updates: between relinearizations)\n", name,
              width);
  std::printf("| updates | Givens median (ms) | p95 (ms) | mean (ms) | = linearize + Givens + solve + evaluate (ms) | "
              "rows rotated | rows solved | factors evaluated | GN steps | relinearization mean (ms) | max (ms) |\n");
  std::printf("|---|---:|---:|---:|---|---:|---:|---:|---:|---:|---:|\n");
  for (size_t w = 0; w < windows.size(); ++w) {
    const Window& win = windows[w];
    const size_t givens = win.givens_times.size();
    double sum = 0.0;
    for (double t : win.givens_times) sum += t;
    const double per = givens > 0 ? 1.0 / static_cast<double>(givens) : 0.0;
    char relin[32] = "-";
    if (win.relinearizations > 0) std::snprintf(relin, sizeof relin, "%.1f", 1e3 * win.relinearize_time / win.relinearizations);
    std::printf("| %zu-%zu | %.2f | %.2f | %.2f | %.2f + %.2f + %.2f + %.2f | %.0f | %.0f | %.0f | %d/%zu | %s | %.1f |\n",
                w * width + 1, w * width + win.updates, 1e3 * Percentile(win.givens_times, 0.5),
                1e3 * Percentile(win.givens_times, 0.95), 1e3 * sum * per, 1e3 * win.linearize * per,
                1e3 * win.givens * per, 1e3 * win.solve * per, 1e3 * win.evaluate * per, win.rows_rotated * per,
                win.rows_solved * per, win.factors_evaluated * per, win.gauss_newton, givens, relin,
                1e3 * win.max_time);
  }
}

// Issue 14's growth measure: the median update (relinearizations included)
// over poses 2000-2500 against the median over poses 500-1000.
void PrintGrowth(const char* name, const OnlineRun& run) {
  std::vector<double> early, late;
  for (const FeedStep& s : run.steps) {
    if (s.item >= 500 && s.item < 1000) early.push_back(s.update.time_s);
    if (s.item >= 2000 && s.item < 2500) late.push_back(s.update.time_s);
  }
  if (early.empty() || late.empty()) return;
  std::printf("%s: median update, poses 500-1000 %.2f ms, poses 2000-2500 %.2f ms: growth %.2fx\n", name,
              1e3 * Percentile(early, 0.5), 1e3 * Percentile(late, 0.5), Percentile(late, 0.5) / Percentile(early, 0.5));
}

void PrintTotals(const char* name, const OnlineRun& run) {
  const Summary& s = run.summary;
  double givens = 0.0;
  for (const FeedStep& st : run.steps) givens += st.update.relinearized ? 0.0 : st.update.factor_time_s;
  std::printf("%-5s %s: S = %.6g (cost %.4f), %zu updates, total %.2f s = linearize %.2f + Givens %.2f + "
              "relinearize/solve %.2f + evaluate %.2f (rest: bookkeeping)\n",
              name, run.failed ? "FAILED" : "ok", run.objective, 0.5 * run.objective, run.steps.size(), s.total_time_s,
              s.linearize_time_s, givens, s.linear_solve_time_s - givens, s.evaluate_time_s);
  if (run.failed) std::printf("      %s\n", s.message.c_str());
}

// The pose-graph run's settings; a negative or zero tuning value means
// IncrementalOptions::PoseGraph()'s.
struct PoseGraphBenchSettings {
  int threads = 2;
  int relinearize_every = 100;
  int window = 250;        // updates per row of the per-update table.
  int batch_every = 500;   // poses between batch re-solves.
  double back_substitution_threshold = -1.0;
  int ordering_window = 0;
  double reorder_work_ratio = -1.0;
  double relinearize_model_error = -1.0;
  bool compare_exact = false;
  bool rise_only = false;
  // RISE and iSAM alternate this many times and the fastest of each is
  // reported: the first run in the process also pays for faulting in the
  // heap's pages, which would otherwise count against RISE alone.
  int repetitions = 1;

  // These settings on top of IncrementalOptions::PoseGraph().
  IncrementalOptions Incremental() const {
    IncrementalOptions o = IncrementalOptions::PoseGraph();
    o.relinearize_every = relinearize_every;
    o.num_threads = threads;
    if (ordering_window > 0) o.ordering_window = ordering_window;
    if (reorder_work_ratio >= 0.0) o.reorder_work_ratio = reorder_work_ratio;
    if (relinearize_model_error >= 0.0) o.relinearize_model_error = relinearize_model_error;
    if (back_substitution_threshold >= 0.0) {
      o.back_substitution_threshold = {back_substitution_threshold, back_substitution_threshold};
    }
    return o;
  }
};

int PoseGraphBench(const std::string& path, const PoseGraphBenchSettings& b) {
  const int threads = b.threads, window = b.window;
  Result<PoseGraph> graph = ReadPoseGraph(path);
  if (!graph.ok()) {
    std::fprintf(stderr, "%s\n", graph.status().message().c_str());
    return 1;
  }
  const IncrementalOptions settings = b.Incremental();
  std::printf("%s: %d poses, %d edges; one pose per update, relinearize every %d, back-substitution threshold %g, "
              "ordering window %d, reorder work ratio %g, relinearize at model error %g, %d thread(s), no robust "
              "kernel\n",
              path.c_str(), graph->num_poses(), graph->num_edges(), settings.relinearize_every,
              settings.back_substitution_threshold.other, settings.ordering_window, settings.reorder_work_ratio,
              settings.relinearize_model_error, threads);
  const bool rise_only = b.rise_only;
  OnlineRun runs[2];
  const IncrementalMethod methods[2] = {IncrementalMethod::kRise, IncrementalMethod::kIsam};
  std::vector<std::array<double, 6>> rise_estimate;
  for (int rep = 0; rep < b.repetitions; ++rep) {
    for (int m = 0; m < (rise_only ? 1 : 2); ++m) {
      OnlineRunOptions o = OnlineRunOptions::PoseGraph();
      o.incremental = settings;
      o.incremental.method = methods[m];
      OnlineRun run = SolvePoseGraphOnline(*graph, o, m == 0 && rep == 0 ? &rise_estimate : nullptr);
      if (b.repetitions > 1) {
        std::printf("%s, run %d of %d: %.2f s\n", m == 0 ? "rise" : "isam", rep + 1, b.repetitions,
                    run.summary.total_time_s);
      }
      if (rep == 0 || run.summary.total_time_s < runs[m].summary.total_time_s) runs[m] = std::move(run);
    }
  }
  std::printf("\n");
  if (b.repetitions > 1) std::printf("fastest of %d runs each:\n", b.repetitions);
  PrintTotals("rise", runs[0]);
  if (!rise_only) {
    PrintTotals("isam", runs[1]);
    std::printf("time ratio rise / isam = %.3f\n", runs[0].summary.total_time_s / runs[1].summary.total_time_s);
  }
  PrintGrowth("rise", runs[0]);
  if (!rise_only) PrintGrowth("isam", runs[1]);
  PrintWindows("rise", runs[0], window);
  if (!rise_only) PrintWindows("isam", runs[1], window);
  if (b.compare_exact) {
    // What the partial back-substitution costs in accuracy, online: RISE
    // again with every row solved, update by update.
    OnlineRunOptions o = OnlineRunOptions::PoseGraph();
    o.incremental = settings;
    o.incremental.back_substitution_threshold = {0.0, 0.0};
    const OnlineRun exact = SolvePoseGraphOnline(*graph, o);
    // And the paper's configuration: every row solved, only about the newest
    // pose ordered last, relinearized at the period only.
    o.incremental.ordering_window = 1;
    o.incremental.reorder_work_ratio = 0.0;
    o.incremental.relinearize_model_error = 0.0;
    const OnlineRun paper = SolvePoseGraphOnline(*graph, o);
    std::printf("\nrise as in the paper (every row solved, ordering window 1, periodic relinearization only): S = %.6g, %.2f s; default / paper time "
                "ratio %.3f\n",
                paper.objective, paper.summary.total_time_s, runs[0].summary.total_time_s / paper.summary.total_time_s);
    PrintGrowth("rise as in the paper", paper);
    PrintWindows("rise as in the paper", paper, window);
    std::vector<double> gaps;
    for (size_t i = 0; i < exact.steps.size() && i < runs[0].steps.size(); ++i) {
      const double e = exact.steps[i].update.objective;
      if (e > 0.0) gaps.push_back(runs[0].steps[i].update.objective / e - 1.0);
    }
    std::printf("\nrise with every row solved: %.2f s (partial: %.2f s, ratio %.3f); S online, partial / exact - 1 "
                "over %zu updates: median %.2e, 95th percentile %.2e, max %.2e, min %.2e; final %.3e\n",
                exact.summary.total_time_s, runs[0].summary.total_time_s,
                runs[0].summary.total_time_s / exact.summary.total_time_s, gaps.size(), Percentile(gaps, 0.5),
                Percentile(gaps, 0.95), gaps.empty() ? 0.0 : *std::max_element(gaps.begin(), gaps.end()),
                gaps.empty() ? 0.0 : *std::min_element(gaps.begin(), gaps.end()), runs[0].objective / exact.objective - 1.0);
  }

  if (rise_only) return 0;
  // Re-solving in batch instead: batch dog-leg (paper preset) on the first k
  // poses, started from RISE's online estimate of them, every batch_every poses.
  std::printf("\nbatch dog-leg re-solve on the first k poses (from RISE's estimate at k) vs RISE's mean update near k\n");
  std::printf("| k | batch solve (s) | iterations | RISE mean update near k (ms) | ratio |\n|---:|---:|---:|---:|---:|\n");
  for (int k = b.batch_every; k <= graph->num_poses(); k += b.batch_every) {
    Problem p;
    for (int i = 0; i < k; ++i) {
      const double* init = runs[0].failed ? graph->poses[i].data() : rise_estimate[i].data();
      p.AddVariable(Manifold::kSe3, VariableRole::kPose, init, 6);
    }
    p.SetConstant(0, true);
    for (const PoseGraph::Edge& e : graph->edges) {
      if (e.i < k && e.j < k) {
        p.AddFactor(std::make_unique<Se3BetweenFactor>(e.i, e.j, Eigen::Map<const Vector6d>(e.measurement.data()),
                                                        e.sqrt_information));
      }
    }
    DogLegOptions d = DogLegOptions::PaperPreset();
    d.settings.num_threads = threads;
    d.settings.linear_solver.dense_threshold = 0;
    Timer t;
    const Summary s = SolveDogLeg(d, &p);
    const double batch = t.ElapsedSeconds();
    double sum = 0.0;
    int count = 0;
    for (const FeedStep& st : runs[0].steps) {
      if (st.step > k - 50 && st.step <= k + 50) sum += st.update.time_s, ++count;
    }
    const double per_update = count > 0 ? sum / count : 0.0;
    std::printf("| %d | %.3f | %d | %.2f | %.0fx |\n", k, batch, s.iterations, 1e3 * per_update,
                per_update > 0 ? batch / per_update : 0.0);
  }
  return 0;
}

// The whole problem in one update, then forced full relinearizations: what
// each phase of a rebuild costs against a batch dog-leg iteration.
int RebuildProfile(const std::string& path, int threads) {
  Result<BalProblem> bal = ReadBal(path);
  if (!bal.ok()) return 1;
  OnlineRunOptions o;  // online BA's defaults.
  o.incremental.num_threads = threads;
  IncrementalSolver solver(o.incremental);
  Problem& p = *solver.mutable_problem();
  AddBalToProblem(*bal, o.kernel, &p);
  Problem batch;
  AddBalToProblem(*bal, o.kernel, &batch);
  DogLegOptions d;
  d.settings.num_threads = threads;
  d.settings.stop.max_iterations = 5;
  Timer t;
  const Summary bs = SolveDogLeg(d, &batch);
  const double per_iteration = t.ElapsedSeconds() / std::max(1, bs.iterations);
  for (int i = 0; i < 6; ++i) {
    const UpdateSummary u = i == 0 ? solver.Update() : solver.Relinearize();
    std::printf("%s: %.1f ms = linearize %.1f + eliminate %.1f + root %.1f + solve %.1f + evaluate %.1f (batch "
                "iteration %.1f ms)\n",
                i == 0 ? "first update" : "relinearize", 1e3 * u.time_s, 1e3 * u.linearize_time_s,
                1e3 * u.eliminate_time_s, 1e3 * u.root_time_s, 1e3 * u.solve_time_s, 1e3 * u.evaluate_time_s,
                1e3 * per_iteration);
  }
  return 0;
}

// Knobs for the online BA feed (defaults: OnlineRunOptions').
struct BalBenchSettings {
  int threads = 2;
  int relinearize_every = -1;  // < 0: the default.
  int local_cameras = -1;      // < 0: the default.
  int global_every = -1;       // < 0: the default.
  std::vector<double> relinearize_threshold, wildfire_threshold;  // {point, other}; empty: the default.
  int final_iterations = -1;
  int final_round = -1;
  bool retriangulate = true;
  bool register_cameras = true;
  double retriangulate_min_gain = -1.0;
  double retriangulate_min_objective = -1.0;
  bool isam = false;
  bool irls = false;
  bool sqrt_cost = false;
  std::vector<int> constant_cameras;
  bool steps = false;  // print every step.
};

// Batch dog-leg and the online feed on one BAL file, in one process: the
// issue's measures (final cost gap, total time ratio, median camera update
// against one batch iteration, growth from the first ten cameras to the
// last ten), and where the online time went.
int BalBench(const std::string& path, const BalBenchSettings& b) {
  Result<BalProblem> bal = ReadBal(path);
  if (!bal.ok()) {
    std::fprintf(stderr, "%s\n", bal.status().message().c_str());
    return 1;
  }
  const std::string name = std::filesystem::path(path).filename().string();
  OnlineRunOptions o;  // online BA's defaults.
  o.incremental.method = b.isam ? IncrementalMethod::kIsam : IncrementalMethod::kRise;
  o.incremental.num_threads = b.threads;
  if (b.relinearize_every >= 0) o.incremental.relinearize_every = b.relinearize_every;
  if (b.local_cameras >= 0) o.incremental.local_cameras = b.local_cameras;
  if (b.global_every > 0) o.incremental.global_step_every = b.global_every;
  if (b.relinearize_threshold.size() == 2) o.incremental.relinearize_threshold = {b.relinearize_threshold[0], b.relinearize_threshold[1]};
  if (b.wildfire_threshold.size() == 2) o.incremental.wildfire_threshold = {b.wildfire_threshold[0], b.wildfire_threshold[1]};
  if (b.final_iterations >= 0) o.final_relinearizations = b.final_iterations;
  if (b.final_round > 0) o.final_round_iterations = b.final_round;
  o.retriangulate = b.retriangulate;
  if (b.irls) o.incremental.robustification = Robustification::kIrls;
  if (b.sqrt_cost) o.incremental.robustification = Robustification::kSqrtCost;
  o.constant_cameras = b.constant_cameras;
  o.register_cameras = b.register_cameras;
  if (b.retriangulate_min_gain >= 0.0) o.retriangulate_min_gain = b.retriangulate_min_gain;
  if (b.retriangulate_min_objective >= 0.0) o.retriangulate_min_objective = b.retriangulate_min_objective;

  Problem batch;
  AddBalToProblem(*bal, o.kernel, &batch);
  DogLegOptions d;
  d.settings.num_threads = b.threads;
  Timer t_batch;
  const Summary bs = SolveDogLeg(d, &batch);
  const double batch_s = t_batch.ElapsedSeconds();
  const double batch_iteration = batch_s / std::max(1, bs.iterations);

  Timer t_online;
  const OnlineRun run = SolveBalOnline(*bal, o);
  const double online_s = t_online.ElapsedSeconds();
  std::vector<double> camera_updates;
  double final_s = 0.0, retriangulate_s = 0.0, linearize_s = 0.0, eliminate_s = 0.0, root_s = 0.0, solve_s = 0.0,
         evaluate_s = 0.0, update_s = 0.0, register_s = 0.0;
  int finals = 0, full = 0;
  double last_online_cost = 0.0;
  for (const FeedStep& st : run.steps) {
    const UpdateSummary& u = st.update;
    if (st.item < 0) {
      final_s += u.time_s + st.retriangulate_time_s;
      ++finals;
      continue;
    }
    camera_updates.push_back(u.time_s + st.retriangulate_time_s + st.register_time_s);
    register_s += st.register_time_s;
    last_online_cost = 0.5 * u.objective;
    update_s += u.time_s;
    retriangulate_s += st.retriangulate_time_s;
    linearize_s += u.linearize_time_s;
    eliminate_s += u.eliminate_time_s;
    root_s += u.root_time_s;
    solve_s += u.solve_time_s;
    evaluate_s += u.evaluate_time_s;
    full += u.relinearized ? 1 : 0;
  }
  const size_t k = std::min<size_t>(10, camera_updates.size());
  const double first10 = Median(std::vector<double>(camera_updates.begin(), camera_updates.begin() + k));
  const double last10 = Median(std::vector<double>(camera_updates.end() - k, camera_updates.end()));
  const double gap = run.objective / (2.0 * bs.final_cost) - 1.0;
  std::printf("| %s | %.6g | %.6g | %+.3f%% | %.3f (%d) | %.3f (online %.3f + final %.3f, %d its) | %.2f | %.2f | %.2f | %s |\n",
              name.c_str(), bs.final_cost, 0.5 * run.objective, 100.0 * gap, batch_s, bs.iterations, online_s,
              online_s - final_s, final_s, finals, online_s / batch_s, Median(camera_updates) / batch_iteration,
              first10 > 0.0 ? last10 / first10 : 0.0, run.failed ? "FAILED" : TerminationTypeName(run.summary.termination));
  std::printf("  online steps: %zu cameras (%d full relinearizations), cost %.6g after the last; update %.3f s = linearize %.3f + eliminate %.3f + "
              "root %.3f + solve %.3f + evaluate %.3f + rest %.3f; retriangulation %.3f s; registration %.3f s; batch "
              "iteration %.4f s\n",
              camera_updates.size(), full, last_online_cost, update_s, linearize_s, eliminate_s, root_s, solve_s, evaluate_s,
              update_s - linearize_s - eliminate_s - root_s - solve_s - evaluate_s, retriangulate_s, register_s,
              batch_iteration);
  if (b.steps) {
    std::printf("| step | camera | cost | acc | rho | relin vars | factors lin | points elim | root cols | moved | "
                "evaluated | retri visited/moved | update (ms) | retri (ms) | reg (ms) | local | lin | elim | root | solve | eval (ms) |\n");
    for (const FeedStep& st : run.steps) {
      const UpdateSummary& u = st.update;
      std::printf("| %d | %d | %.6g | %d | %.3g | %s%d | %d | %d | %d | %d | %d | %d/%d | %.2f | %.2f | %.2f | %s | %.2f | "
                  "%.2f | %.2f | %.2f | %.2f |\n",
                  st.step, st.item, 0.5 * u.objective, u.accepted, u.rho, u.relinearized ? "all " : "",
                  u.variables_relinearized, u.factors_linearized, u.points_eliminated, u.root_refactored,
                  u.variables_moved, u.factors_evaluated, st.retriangulation_visited, st.retriangulated, 1e3 * u.time_s,
                  1e3 * st.retriangulate_time_s, 1e3 * st.register_time_s,
                  u.local_step ? std::to_string(u.local_variables).c_str() : "-", 1e3 * u.linearize_time_s, 1e3 * u.eliminate_time_s,
                  1e3 * u.root_time_s, 1e3 * u.solve_time_s, 1e3 * u.evaluate_time_s);
    }
  }
  return run.failed ? 1 : 0;
}

}  // namespace
}  // namespace rise

int main(int argc, char** argv) {
  // As the rise command does (apps/rise.cc): large blocks stay in the heap.
  mallopt(M_MMAP_THRESHOLD, 32 << 20);
  mallopt(M_TRIM_THRESHOLD, 256 << 20);
  CLI::App app{"RISE online, side by side with its alternatives: pose graphs one pose per update (RISE vs iSAM and "
               "batch re-solves), BAL camera by camera (RISE vs batch dog-leg)"};
  std::string posegraph;
  std::vector<std::string> bal;
  rise::PoseGraphBenchSettings g;
  int& threads = g.threads;
  rise::BalBenchSettings b;
  app.add_option("--posegraph", posegraph, "pose-graph file (EDGE3 / g2o)");
  app.add_option("--bal", bal, "BAL files");
  app.add_option("--threads", threads)->check(CLI::Range(1, 64))->capture_default_str();
  app.add_option("--relinearize-every", g.relinearize_every, "pose graph")->check(CLI::PositiveNumber)->capture_default_str();
  app.add_option("--bal-relinearize-every", b.relinearize_every, "BAL: full relinearization period (default: IncrementalOptions'; 0: fluid only)");
  app.add_option("--relinearize-threshold", b.relinearize_threshold, "BAL: fluid relinearization thresholds POINT OTHER")
      ->expected(2);
  app.add_option("--local-cameras", b.local_cameras,
                 "BAL: older cameras a local step frees beside the new one (default: IncrementalOptions'; 0: global steps)")
      ->check(CLI::Range(0, 1000000));
  app.add_option("--global-step-every", b.global_every,
                 "BAL: with local steps, every N-th update steps on everything (default: IncrementalOptions')");
  app.add_option("--wildfire-threshold", b.wildfire_threshold, "BAL: wildfire thresholds POINT OTHER")->expected(2);
  app.add_option("--final-iterations", b.final_iterations, "BAL: batch dog-leg iterations after the last camera");
  app.add_option("--final-round", b.final_round, "BAL: batch iterations between re-triangulations after the last camera");
  app.add_flag("!--no-retriangulate", b.retriangulate, "BAL: no re-triangulation");
  app.add_option("--retriangulate-min-gain", b.retriangulate_min_gain, "BAL: relative gain a re-triangulation must bring");
  app.add_option("--retriangulate-min-objective", b.retriangulate_min_objective,
                 "BAL: mean objective per observation a point needs to be re-triangulated");
  app.add_flag("!--no-register", b.register_cameras, "BAL: new cameras and points keep their file values");
  app.add_flag("--irls", b.irls, "BAL: the online model robustified by IRLS (the default)");
  app.add_flag("--sqrt-cost", b.sqrt_cost, "BAL: the online model robustified by sqrt(C) instead of IRLS");
  app.add_option("--constant-cameras", b.constant_cameras, "BAL: cameras held constant")->delimiter(',');
  app.add_flag("--isam", b.isam, "BAL: iSAM instead of RISE");
  app.add_flag("--steps", b.steps, "BAL: print every step");
  bool profile = false;
  app.add_flag("--rebuild-profile", profile, "BAL: time the phases of full relinearizations of the whole problem");
  app.add_option("--window", g.window, "updates per row of the per-update table")->check(CLI::PositiveNumber)->capture_default_str();
  app.add_option("--batch-every", g.batch_every, "poses between batch re-solves")->check(CLI::PositiveNumber)->capture_default_str();
  app.add_option("--back-substitution-threshold", g.back_substitution_threshold,
                 "pose graph: partial back-substitution threshold (default: IncrementalOptions::PoseGraph()'s)");
  app.add_option("--ordering-window", g.ordering_window,
                 "pose graph: updates whose variables a relinearization orders last (default: IncrementalOptions::PoseGraph()'s)");
  app.add_option("--reorder-work-ratio", g.reorder_work_ratio,
                 "pose graph: Givens work beyond the first updates', in rebuilds, that triggers an early "
                 "relinearization (default: IncrementalOptions::PoseGraph()'s)");
  app.add_option("--relinearize-model-error", g.relinearize_model_error,
                 "pose graph: relative error of the linear model's objective that triggers a relinearization "
                 "(default: IncrementalOptions::PoseGraph()'s)");
  app.add_flag("--rise-only", g.rise_only, "pose graph: RISE alone (no iSAM run, no batch re-solves)");
  app.add_option("--repetitions", g.repetitions,
                 "pose graph: RISE and iSAM alternate this many times; the fastest run of each is reported")
      ->check(CLI::PositiveNumber);
  app.add_flag("--compare-exact", g.compare_exact,
               "pose graph: RISE again with every row back-substituted (the online objective's gap to it), and "
               "as in the paper (also ordering window 1)");
  CLI11_PARSE(app, argc, argv);
  b.threads = threads;
  int rc = 0;
  if (!posegraph.empty()) rc |= rise::PoseGraphBench(posegraph, g);
  if (!bal.empty()) {
    std::printf("BAL camera by camera, %d thread(s): batch dog-leg vs RISE online (%s), pseudo-Huber b = 1\n\n", threads,
                b.isam ? "iSAM" : "RISE");
    std::printf("| problem | batch cost | online cost | gap | batch s (iterations) | online s | online / batch | "
                "median camera update / batch iteration | last 10 / first 10 | termination |\n");
    std::printf("|---|---:|---:|---:|---:|---:|---:|---:|---:|---|\n");
    for (const std::string& path : bal) rc |= profile ? rise::RebuildProfile(path, threads) : rise::BalBench(path, b);
  }
  return rc;
}
