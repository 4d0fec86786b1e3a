// SPDX-License-Identifier: BSD-3-Clause
// RISE vs iSAM on one online feed, in one process: per-update time as the
// problem grows, the total-time ratio, and what re-solving in batch at the
// same sizes would cost instead (docs/benchmarks.md).
#include <cstdio>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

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
  double givens_time = 0.0, relinearize_time = 0.0, max_time = 0.0;
};

void PrintWindows(const char* name, const OnlineRun& run, int width) {
  std::vector<Window> windows;
  for (const FeedStep& s : run.steps) {
    const size_t w = static_cast<size_t>((s.step - 1) / width);
    if (windows.size() <= w) windows.resize(w + 1);
    Window& win = windows[w];
    ++win.updates;
    if (s.update.relinearized) ++win.relinearizations, win.relinearize_time += s.update.time_s;
    else win.givens_time += s.update.time_s;
    win.max_time = std::max(win.max_time, s.update.time_s);
  }
  std::printf("\n%s: per-update wall time by window of %d updates\n", name, width);
  std::printf("| updates | mean, Givens updates (ms) | mean, relinearizations (ms) | max (ms) |\n|---|---:|---:|---:|\n");
  for (size_t w = 0; w < windows.size(); ++w) {
    const Window& win = windows[w];
    const int givens = win.updates - win.relinearizations;
    char relin[32] = "-";
    if (win.relinearizations > 0) std::snprintf(relin, sizeof relin, "%.1f", 1e3 * win.relinearize_time / win.relinearizations);
    std::printf("| %zu-%zu | %.2f | %s | %.1f |\n", w * width + 1, w * width + win.updates,
                givens > 0 ? 1e3 * win.givens_time / givens : 0.0, relin, 1e3 * win.max_time);
  }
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

int PoseGraphBench(const std::string& path, int threads, int relinearize_every, int window, int batch_every) {
  Result<PoseGraph> graph = ReadPoseGraph(path);
  if (!graph.ok()) {
    std::fprintf(stderr, "%s\n", graph.status().message().c_str());
    return 1;
  }
  std::printf("%s: %d poses, %d edges; one pose per update, relinearize every %d, %d thread(s), no robust kernel\n",
              path.c_str(), graph->num_poses(), graph->num_edges(), relinearize_every, threads);
  OnlineRun runs[2];
  const IncrementalMethod methods[2] = {IncrementalMethod::kRise, IncrementalMethod::kIsam};
  std::vector<std::array<double, 6>> rise_estimate;
  for (int m = 0; m < 2; ++m) {
    OnlineRunOptions o;
    o.incremental.method = methods[m];
    o.incremental.relinearize_every = relinearize_every;
    o.incremental.num_threads = threads;
    runs[m] = SolvePoseGraphOnline(*graph, o, m == 0 ? &rise_estimate : nullptr);
  }
  std::printf("\n");
  PrintTotals("rise", runs[0]);
  PrintTotals("isam", runs[1]);
  std::printf("time ratio rise / isam = %.3f\n", runs[0].summary.total_time_s / runs[1].summary.total_time_s);
  PrintWindows("rise", runs[0], window);
  PrintWindows("isam", runs[1], window);

  // Re-solving in batch instead: batch dog-leg (paper preset) on the first k
  // poses, started from RISE's online estimate of them, every batch_every poses.
  std::printf("\nbatch dog-leg re-solve on the first k poses (from RISE's estimate at k) vs RISE's mean update near k\n");
  std::printf("| k | batch solve (s) | iterations | RISE mean update near k (ms) | ratio |\n|---:|---:|---:|---:|---:|\n");
  for (int k = batch_every; k <= graph->num_poses(); k += batch_every) {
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

int BalBench(const std::string& path, int threads, int relinearize_every) {
  Result<BalProblem> bal = ReadBal(path);
  if (!bal.ok()) {
    std::fprintf(stderr, "%s\n", bal.status().message().c_str());
    return 1;
  }
  std::printf("%s: %d cameras, %d points, %d observations; camera by camera, relinearize every %d, %d thread(s), "
              "pseudo-Huber b = 1\n",
              path.c_str(), bal->num_cameras(), bal->num_points(), bal->num_observations(), relinearize_every, threads);
  OnlineRun runs[2];
  const IncrementalMethod methods[2] = {IncrementalMethod::kRise, IncrementalMethod::kIsam};
  for (int m = 0; m < 2; ++m) {
    OnlineRunOptions o = BalOnlineDefaults(methods[m]);
    o.incremental.relinearize_every = relinearize_every;
    o.incremental.num_threads = threads;
    o.final_relinearizations = 0;  // the online estimate after each camera, no polish.
    runs[m] = SolveBalOnline(*bal, o);
  }
  Problem batch;
  AddBalToProblem(*bal, BalOnlineDefaults(IncrementalMethod::kRise).kernel, &batch);
  DogLegOptions d;
  d.settings.num_threads = threads;
  Timer t;
  const Summary s = SolveDogLeg(d, &batch);
  std::printf("batch dog-leg: cost %.6g in %.2f s (%d iterations)\n", s.final_cost, t.ElapsedSeconds(), s.iterations);
  PrintTotals("rise", runs[0]);
  PrintTotals("isam", runs[1]);
  std::printf("\n| step | camera | rise cost | rise update (s) | isam cost | isam update (s) |\n|---:|---:|---:|---:|---:|---:|\n");
  for (size_t i = 0; i < std::max(runs[0].steps.size(), runs[1].steps.size()); ++i) {
    auto cell = [&](int m, bool cost) {
      if (i >= runs[m].steps.size()) return std::string("-");
      char buf[64];
      std::snprintf(buf, sizeof buf, cost ? "%.6g" : "%.3f",
                    cost ? 0.5 * runs[m].steps[i].update.objective : runs[m].steps[i].update.time_s);
      return std::string(buf);
    };
    const int camera = i < runs[0].steps.size() ? runs[0].steps[i].item : runs[1].steps[i].item;
    std::printf("| %zu | %d | %s | %s | %s | %s |\n", i + 1, camera, cell(0, true).c_str(), cell(0, false).c_str(),
                cell(1, true).c_str(), cell(1, false).c_str());
  }
  return 0;
}

}  // namespace
}  // namespace rise

int main(int argc, char** argv) {
  CLI::App app{"RISE vs iSAM online, side by side (pose graphs one pose per update, BAL camera by camera)"};
  std::string posegraph, bal;
  int threads = 2, relinearize_every = 100, window = 250, batch_every = 500, bal_relinearize_every = 1;
  app.add_option("--posegraph", posegraph, "pose-graph file (EDGE3 / g2o)");
  app.add_option("--bal", bal, "BAL file");
  app.add_option("--threads", threads)->check(CLI::Range(1, 64))->capture_default_str();
  app.add_option("--relinearize-every", relinearize_every, "pose graph")->check(CLI::PositiveNumber)->capture_default_str();
  app.add_option("--bal-relinearize-every", bal_relinearize_every)->check(CLI::PositiveNumber)->capture_default_str();
  app.add_option("--window", window, "updates per row of the per-update table")->check(CLI::PositiveNumber)->capture_default_str();
  app.add_option("--batch-every", batch_every, "poses between batch re-solves")->check(CLI::PositiveNumber)->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  int rc = 0;
  if (!posegraph.empty()) rc |= rise::PoseGraphBench(posegraph, threads, relinearize_every, window, batch_every);
  if (!bal.empty()) rc |= rise::BalBench(bal, threads, bal_relinearize_every);
  return rc;
}
