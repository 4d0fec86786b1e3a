// SPDX-License-Identifier: BSD-3-Clause
// rise bench bal FILE...: every method on every file in one process, side by side.
#include <cstdio>
#include <iostream>
#include <map>

#include "commands.h"
#include "rise/io/bal.h"
#include "rise/solve/method.h"

namespace rise::app {
namespace {

struct BenchArgs {
  std::vector<std::string> files;
  std::vector<std::string> solvers = {"dogleg", "lm", "ceres-lm", "ceres-dogleg"};
  std::string loss = "pseudo-huber";
  double loss_scale = 1.0;
  int threads = 1;
  int max_iterations = 100;
  int repetitions = 1;
};

int RunBenchBal(const BenchArgs& args) {
  Result<LossType> loss = ParseLossType(args.loss);
  if (!loss.ok()) {
    PrintError("bench", loss.status().message());
    return 2;
  }
  RobustKernel kernel;
  kernel.type = *loss;
  kernel.scale = args.loss_scale;
  if (Status s = kernel.Validate(); !s.ok()) {
    PrintError("bench", "--loss-scale " + std::to_string(args.loss_scale) + ": must be finite and > 0");
    return 2;
  }
  std::printf("loss %s (scale %g), threads %d, max iterations %d, best of %d\n\n", args.loss.c_str(),
              args.loss_scale, args.threads, args.max_iterations, args.repetitions);
  std::printf("| problem | solver | initial cost | final cost | vs ceres-lm | iterations | wall time (s) | time / ceres-lm | termination |\n");
  std::printf("|---|---|---:|---:|---:|---:|---:|---:|---|\n");
  int status = 0;
  for (const std::string& file : args.files) {
    Result<BalProblem> bal = ReadBal(file);
    if (!bal.ok()) {
      PrintError("bench", bal.status().message());
      status = 1;
      continue;
    }
    std::map<std::string, Summary> results;
    for (const std::string& solver : args.solvers) {
      Result<Method> method = ParseMethod(solver);
      if (!method.ok()) {
        PrintError("bench", method.status().message());
        return 2;
      }
      SolveOptions options;
      options.method = *method;
      options.num_threads = args.threads;
      options.max_iterations = args.max_iterations;
      Summary best;
      for (int rep = 0; rep < args.repetitions; ++rep) {
        Problem problem;
        AddBalToProblem(*bal, kernel, &problem);
        const Summary s = Solve(options, &problem);
        if (rep == 0 || s.total_time_s < best.total_time_s) best = s;
      }
      results[solver] = best;
    }
    const auto ref = results.find("ceres-lm");
    std::string name = file.substr(file.find_last_of('/') + 1);
    for (const std::string& solver : args.solvers) {
      const Summary& s = results[solver];
      char cost_ratio[32] = "-", time_ratio[32] = "-";
      if (ref != results.end() && ref->second.final_cost > 0) {
        std::snprintf(cost_ratio, sizeof(cost_ratio), "%+.3f%%",
                      100.0 * (s.final_cost - ref->second.final_cost) / ref->second.final_cost);
        std::snprintf(time_ratio, sizeof(time_ratio), "%.2f", s.total_time_s / ref->second.total_time_s);
      }
      std::printf("| %s | %s | %.6e | %.6e | %s | %d | %.3f | %s | %s |\n", name.c_str(), solver.c_str(),
                  s.initial_cost, s.final_cost, cost_ratio, s.iterations, s.total_time_s, time_ratio,
                  TerminationTypeName(s.termination));
      std::fflush(stdout);
    }
  }
  return status;
}

}  // namespace

void RegisterBench(CLI::App* app, int* exit_code) {
  CLI::App* bench = app->add_subcommand("bench", "Benchmarks that run the alternatives side by side");
  bench->require_subcommand(1);
  auto args = std::make_shared<BenchArgs>();
  args->threads = DefaultThreads();
  CLI::App* bal = bench->add_subcommand("bal", "dogleg, lm, ceres-lm, ceres-dogleg on each BAL file");
  bal->add_option("FILES", args->files, "BAL files")->required();
  bal->add_option("--solvers", args->solvers, "methods to run")
      ->delimiter(',')
      ->check(CLI::IsMember({"dogleg", "gn", "lm", "ceres-lm", "ceres-dogleg"}))
      ->capture_default_str();
  bal->add_option("--loss", args->loss)->capture_default_str();
  bal->add_option("--loss-scale", args->loss_scale)->capture_default_str();
  bal->add_option("--threads", args->threads)->check(CLI::Range(1, 1024))->capture_default_str();
  bal->add_option("--max-iterations", args->max_iterations)->capture_default_str();
  bal->add_option("--repetitions", args->repetitions, "runs per method; the fastest is reported")
      ->check(CLI::Range(1, 1000))
      ->capture_default_str();
  bal->callback([args, exit_code] { *exit_code = RunBenchBal(*args); });
}

}  // namespace rise::app
