// SPDX-License-Identifier: BSD-3-Clause
// rise posegraph: solve a 3-D pose-graph file (EDGE3/VERTEX3 or g2o), batch or incremental.
#include <algorithm>
#include <cstdio>
#include <iostream>
#include <memory>
#include <string>
#include <vector>

#include "rise/core/statistics.h"
#include "rise/core/timer.h"
#include "rise/io/atomic_file.h"
#include "rise/io/pose_graph.h"

#include "rise/online/solve.h"

#include "commands.h"
#include "external_tool.h"

namespace rise::app {
namespace {

constexpr const char* kCmd = "posegraph";

struct PoseGraphArgs {
  std::string input;
  std::string solver = "dogleg";
  std::string loss = "none";
  double loss_scale = 1.0;
  std::string kernel_mode = "component";
  std::string information = "auto";
  std::string robustification = "irls";
  int relinearize_every = 100;
  double reorder_work_ratio = IncrementalOptions::PoseGraph().reorder_work_ratio;
  double relinearize_model_error = IncrementalOptions::PoseGraph().relinearize_model_error;
  std::string parametrization = "se3";
  int max_iterations = 100;
  bool max_iterations_given = false;
  bool paper_preset = false;
  int threads = 1;
  std::string report, output;
  std::string covariance, covariance_gauge = "constant";
  std::string plot;
  bool quiet = false;
};

std::string UpdateRow(const UpdateSummary& u) {
  char buf[256];
  std::snprintf(buf,
                sizeof(buf),
                "%6d  %13.6e  %-5s  %-5s  %10.3e  %10.3e  %-3s  %8.4fs%s%s",
                u.update,
                u.objective,
                u.relinearized ? "yes" : "no",
                StepKindName(u.step_kind),
                u.radius,
                u.rho,
                u.accepted ? "yes" : "no",
                u.time_s,
                u.failed ? "  FAILED: " : "",
                u.failed ? u.message.c_str() : "");
  return buf;
}

// Per-update time as the graph grows: the updates between relinearizations
// (what a new pose costs) apart from the relinearizations, in windows of
// 500 updates, with what each update touched.
nlohmann::json UpdateTimingToJson(const std::vector<UpdateSummary>& updates) {
  constexpr size_t kWindow = 500;
  nlohmann::json windows = nlohmann::json::array();
  std::vector<double> all_givens;
  for (size_t begin = 0; begin < updates.size(); begin += kWindow) {
    const size_t end = std::min(updates.size(), begin + kWindow);
    std::vector<double> givens, relin;
    double rotated = 0.0, solved = 0.0, evaluated = 0.0;
    int gauss_newton = 0;
    for (size_t i = begin; i < end; ++i) {
      const UpdateSummary& u = updates[i];
      if (u.relinearized) {
        relin.push_back(u.time_s);
        continue;
      }
      givens.push_back(u.time_s);
      rotated += u.rows_touched;
      solved += u.rows_solved;
      evaluated += u.factors_evaluated;
      gauss_newton += u.step_kind == StepKind::kGaussNewton ? 1 : 0;
    }
    all_givens.insert(all_givens.end(), givens.begin(), givens.end());
    const double per = givens.empty() ? 0.0 : 1.0 / static_cast<double>(givens.size());
    double relin_sum = 0.0;
    for (double t : relin) relin_sum += t;
    windows.push_back({{"first_update", begin + 1},
                       {"last_update", end},
                       {"updates", givens.size()},
                       {"median_s", Percentile(givens, 0.5)},
                       {"p95_s", Percentile(givens, 0.95)},
                       {"max_s", givens.empty() ? 0.0 : *std::max_element(givens.begin(), givens.end())},
                       {"mean_rows_rotated", rotated * per},
                       {"mean_rows_solved", solved * per},
                       {"mean_factors_evaluated", evaluated * per},
                       {"gauss_newton_steps", gauss_newton},
                       {"relinearizations", relin.size()},
                       {"relinearization_mean_s", relin.empty() ? 0.0 : relin_sum / static_cast<double>(relin.size())}});
  }
  return {{"window", kWindow},
          {"median_s", Percentile(all_givens, 0.5)},
          {"p95_s", Percentile(all_givens, 0.95)},
          {"windows", windows}};
}

int RunPoseGraph(const PoseGraphArgs& args) {
  Result<LossType> loss = ParseLossType(args.loss);
  if (!loss.ok()) {
    PrintError(kCmd, "--loss: " + loss.status().message());
    return 2;
  }
  Result<Method> method = ParseMethod(args.solver);
  if (!method.ok()) {
    PrintError(kCmd, "--solver: " + method.status().message());
    return 2;
  }
  PoseGraphSolveOptions o;
  o.solve.method = *method;
  o.kernel = RobustKernel{
      *loss, args.loss_scale, args.kernel_mode == "block" ? KernelMode::kPerBlock : KernelMode::kPerComponent};
  if (Status s = o.kernel.Validate(); !s.ok()) {
    PrintError(kCmd, "--loss-scale " + std::to_string(args.loss_scale) + ": must be finite and > 0");
    return 2;
  }
  Result<Robustification> how = ParseRobustification(args.robustification);
  if (!how.ok()) {
    PrintError(kCmd, how.status().message());
    return 2;
  }
  o.solve.robustification = *how;
  o.solve.paper_preset = args.paper_preset;
  o.solve.max_iterations =
      args.max_iterations_given ? args.max_iterations : (args.paper_preset ? -1 : args.max_iterations);
  o.solve.num_threads = args.threads;
  o.incremental.relinearize_every = args.relinearize_every;
  o.incremental.reorder_work_ratio = args.reorder_work_ratio;
  o.incremental.relinearize_model_error = args.relinearize_model_error;
  Result<PoseParametrization> parametrization = ParsePoseParametrization(args.parametrization);
  if (!parametrization.ok()) {
    PrintError(kCmd, "--parametrization: " + parametrization.status().message());
    return 2;
  }
  o.pose_parametrization = *parametrization;
  const InformationConvention convention = args.information == "sqrt"   ? InformationConvention::kSquareRoot
                                           : args.information == "info" ? InformationConvention::kInformation
                                                                        : InformationConvention::kAuto;
  PlotTool plot;
  if (!args.plot.empty()) {
    if (const int code = PreparePlot(kCmd, args.plot, "plot_run.py", &plot); code != 0) return code;
  }
  if (Result<CovarianceGauge> g = ParseCovarianceGauge(args.covariance_gauge); !g.ok()) {
    PrintError(kCmd, g.status().message());
    return 2;
  }
  if (!OutputsWritable(kCmd, {{"--output", args.output},
                              {"--report", args.report},
                              {"--covariance", args.covariance},
                              {"--plot", args.plot},
                              {"--plot", PlotCsvPath(args.plot)}})) {
    return 1;
  }

  const Timer timer;
  Result<PoseGraph> graph = ReadPoseGraph(args.input, convention);
  if (!graph.ok()) {
    PrintError(kCmd, graph.status().message());
    return 1;
  }
  const double read_time = timer.ElapsedSeconds();
  const bool incremental = IsIncremental(*method);
  // A graph in several parts has no data fixing the parts to each other.
  const std::vector<std::vector<int>> parts = PoseGraphComponents(*graph);
  std::string parts_warning;
  if (parts.size() > 1) {
    parts_warning = args.input + ": the graph falls into " + DescribeComponents(parts) +
                    ". Each part's first pose is held constant as its own gauge; no edge places the parts "
                    "relative to each other";
    std::cout << "warning: " << parts_warning << "\n";
  }
  if (!args.quiet) {
    std::cout << "rise posegraph: " << args.input << ": " << graph->num_poses() << " poses, " << graph->num_edges()
              << " edges (" << (graph->has_initial_poses ? "vertices given" : "poses chained from odometry")
              << ", read in " << read_time << " s)\n"
              << "solver " << args.solver << ", loss " << args.loss << " (scale " << args.loss_scale << ", per "
              << args.kernel_mode << "), threads " << args.threads << ", pose 0 held constant";
    if (incremental) {
      std::cout << ", relinearize every " << args.relinearize_every << ", new poses predicted from the odometry\n"
                << "update  objective S      relin  kind   radius      rho         acc  time\n";
    } else {
      std::cout << ", " << (args.paper_preset ? "paper preset" : "BA-style defaults") << "\n"
                << IterationTableHeader() << "\n";
    }
    std::cout << std::flush;
    // One line per relinearization (and every failure) keeps 2500 updates readable.
    o.update_callback = [](const UpdateSummary& u) {
      if (u.relinearized || u.failed || u.update == 1) std::cout << UpdateRow(u) << std::endl;
    };
    o.solve.callback = [](const IterationRecord& r) {
      std::cout << IterationTableRow(r) << std::endl;
      return true;
    };
  }
  Result<PoseGraphRun> run = Solve(o, *graph);
  if (!run.ok()) {
    PrintError(kCmd, run.status().message());
    return 2;
  }
  {  // Printed with --quiet too: it drops the progress, not the result.
    for (const std::string& w : run->summary.warnings) std::cout << "warning: " << w << "\n";
    // The report lists it with the solver's (it was printed before the solve).
    if (!parts_warning.empty()) run->summary.warnings.insert(run->summary.warnings.begin(), parts_warning);
    char buf[512];
    std::snprintf(buf,
                  sizeof(buf),
                  "%s: %s; objective S %.6e -> %.6e (cost S/2 %.6e -> %.6e), %d %s, %.3f s; %s",
                  args.solver.c_str(),
                  run->termination.c_str(),
                  run->initial_objective,
                  run->objective,
                  0.5 * run->initial_objective,
                  0.5 * run->objective,
                  run->iterations,
                  incremental ? "updates" : "iterations",
                  run->time_s,
                  run->message.c_str());
    std::cout << buf << std::endl;
  }
  if (run->failed) {
    PrintError(kCmd, args.solver + " failed: " + run->message + " (no output written)");
    return 1;
  }

  FileTransaction outputs;
  Status s;
  PoseGraph solved = *graph;
  solved.poses = run->estimate;
  solved.has_initial_poses = true;
  if (!args.output.empty()) s = WritePoseGraphG2o(solved, args.output, &outputs);
  nlohmann::json covariance;
  if (s.ok() && !args.covariance.empty()) {
    // At the solved poses, each part's first pose held (the solvers' gauge).
    Problem problem;
    const PoseGraphIds ids = AddPoseGraphToProblem(solved, o.kernel, &problem);
    for (const std::vector<int>& part : parts) problem.SetConstant(ids.poses[part[0]], true);
    s = StageCovariance(problem, *ParseCovarianceGauge(args.covariance_gauge), args.threads, args.covariance,
                        &outputs, &covariance);
  }
  if (s.ok() && !args.report.empty()) {
    nlohmann::json j = SummaryToJson(run->summary);
    j["input"] = args.input;
    j["solver"] = args.solver;
    j["loss"] = args.loss;
    j["loss_scale"] = args.loss_scale;
    j["kernel_mode"] = args.kernel_mode;
    j["information"] = args.information;
    j["num_poses"] = graph->num_poses();
    j["num_edges"] = graph->num_edges();
    j["num_components"] = parts.size();
    j["initial_objective"] = run->initial_objective;
    j["objective"] = run->objective;
    j["cost"] = 0.5 * run->objective;
    j["time_s"] = run->time_s;
    j["read_time_s"] = read_time;
    if (incremental) {
      j["relinearize_every"] = args.relinearize_every;
      j["reorder_work_ratio"] = args.reorder_work_ratio;
      j["relinearize_model_error"] = args.relinearize_model_error;
      j["parametrization"] = args.parametrization;
      j["updates"] = run->iterations;
      j["update_timing"] = UpdateTimingToJson(run->updates);
    } else {
      j["paper_preset"] = args.paper_preset;
      j["robustification"] = args.robustification;
    }
    if (!covariance.is_null()) j["covariance"] = covariance;
    s = outputs.AddText(args.report, j.dump(2) + "\n");
  }
  if (s.ok() && !args.plot.empty()) {
    std::string csv;
    if (incremental) {
      std::vector<OnlineRow> rows;
      for (const UpdateSummary& u : run->updates) {
        rows.push_back({u.update, u.update - 1, 0.5 * u.objective, u.rho, u.radius, u.time_s, u.accepted,
                        u.relinearized});
      }
      csv = UpdatesCsv("pose", rows);
    } else {
      csv = IterationsCsv(run->summary);
    }
    s = StagePlot(plot, {csv}, args.plot, &outputs);
    if (s.ok()) s = outputs.AddText(PlotCsvPath(args.plot), csv);
  }
  return CommitOutputs(kCmd, s, &outputs);
}

}  // namespace

void RegisterPoseGraph(CLI::App* app, int* exit_code) {
  auto args = std::make_shared<PoseGraphArgs>();
  args->threads = DefaultThreads();
  CLI::App* cmd = app->add_subcommand("posegraph", "Solve a 3-D pose graph (EDGE3/VERTEX3 or g2o SE3:QUAT)");
  cmd->add_option("FILE", args->input, "pose-graph file")->required();
  cmd->add_option("--solver", args->solver, "dogleg | gn | lm (batch) or rise | isam (one pose per update)")
      ->check(CLI::IsMember({"dogleg", "gn", "lm", "rise", "isam"}))
      ->capture_default_str();
  cmd->add_option("--loss", args->loss, "none | huber | pseudo-huber | cauchy")
      ->check(CLI::IsMember({"none", "huber", "pseudo-huber", "cauchy"}))
      ->capture_default_str();
  cmd->add_option("--loss-scale", args->loss_scale, "kernel scale b (whitened units)")->capture_default_str();
  cmd->add_option("--kernel-mode", args->kernel_mode, "component (each whitened scalar) | block (each edge)")
      ->check(CLI::IsMember({"component", "block"}))
      ->capture_default_str();
  cmd->add_option("--information", args->information, "auto | sqrt | info: how the 21 matrix entries are read")
      ->check(CLI::IsMember({"auto", "sqrt", "info"}))
      ->capture_default_str();
  cmd->add_option("--relinearize-every", args->relinearize_every, "incremental relinearization period")
      ->check(CLI::Range(1, 1000000000))
      ->capture_default_str();
  cmd->add_option("--relinearize-model-error", args->relinearize_model_error,
                  "rise, no --loss: also relinearize once the linear model's objective at the estimate is off the "
                  "true one by this fraction (0: the period only)")
      ->check(NonNegativeReal())
      ->capture_default_str();
  cmd->add_option("--reorder-work-ratio", args->reorder_work_ratio,
                  "incremental: also relinearize (and reorder) once the Givens work the aging ordering added passes "
                  "this many times the last relinearization's (0: the period only)")
      ->check(NonNegativeReal())
      ->capture_default_str();
  cmd->add_option("--parametrization",
                  args->parametrization,
                  "incremental (rise, isam) poses: se3 | euler (iSAM 1.6's x, y, z, yaw, pitch, roll, additive; "
                  "gimbal lock at pitch +-90 deg); batch solvers always use se3")
      ->check(CLI::IsMember({"se3", "euler"}))
      ->capture_default_str();
  CLI::Option* max_it = cmd->add_option("--max-iterations", args->max_iterations, "batch k_max")
                            ->check(CLI::NonNegativeNumber)
                            ->capture_default_str();
  cmd->add_flag(
      "--paper-preset",
      args->paper_preset,
      "batch: the paper's settings (Delta_0 = 1, eps = 0.01 with eps2 absolute, k_max = 500, lambda_0 = 1e-6, "
      "no Jacobian scaling)");
  cmd->add_option("--robustification", args->robustification, "batch: sqrt-cost | irls")
      ->check(CLI::IsMember({"sqrt-cost", "irls"}))
      ->capture_default_str();
  cmd->add_option("--threads", args->threads, "threads (results are deterministic per count)")
      ->check(CLI::Range(1, 1024))
      ->capture_default_str();
  cmd->add_option("--report", args->report, "write a JSON report");
  cmd->add_option("--plot", args->plot,
                  "draw cost and |gradient| per iteration (rise/isam: cost and time per pose) as .svg or .png, "
                  "with the data as CSV beside it (needs python3 with matplotlib)");
  cmd->add_option("--covariance", args->covariance,
                  "write the marginal covariance (6x6, tangent (w, t)) of every free pose at the estimate as JSON");
  cmd->add_option("--covariance-gauge", args->covariance_gauge,
                  "constant: each part's first pose held | min-norm: pseudo-inverse (dense, small graphs)")
      ->capture_default_str();
  cmd->add_option("--output", args->output, "write the solved graph as g2o (VERTEX_SE3:QUAT + EDGE_SE3:QUAT)");
  cmd->add_flag("--quiet", args->quiet, "no progress (header, per-iteration or per-update lines); the result line stays");
  cmd->callback([args, exit_code, max_it] {
    args->max_iterations_given = max_it->count() > 0;
    *exit_code = RunPoseGraph(*args);
  });
}

}  // namespace rise::app
