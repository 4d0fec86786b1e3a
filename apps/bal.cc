// SPDX-License-Identifier: BSD-3-Clause
// rise bal: batch bundle adjustment of a BAL file.
#include <iostream>
#include <sstream>

#include "commands.h"
#include "external_tool.h"
#include "rise/core/timer.h"
#include "rise/io/bal.h"
#include "rise/io/synthetic_bal.h"
#include "rise/online/solve.h"

namespace rise::app {

namespace {

struct BalArgs {
  std::string input;
  std::string solver = "dogleg";
  int max_iterations = 100;
  int threads = 1;
  // The paper's Sec. VI settings instead of the BA defaults (SolveOptions::paper_preset).
  bool paper_preset = false;
  std::string loss = "pseudo-huber";
  double loss_scale = 1.0;
  std::string linear_solver = "schur";
  std::vector<int> constant_cameras;
  std::string output, ply, report;
  std::string covariance, covariance_gauge = "constant";
  std::string plot;
  PlotTool plot_tool;  // found before any work when --plot is given.
  bool quiet = false;
  bool max_iterations_given = false;
  // --solver rise | isam: camera by camera.
  int relinearize_every = IncrementalOptions().relinearize_every;  // and what moved, always.
  LocalStepArgs local;
  int final_relinearizations = 100;
  bool retriangulate = true;
};

// Prints the outcome, then stages every requested output and publishes them
// together: a failure in any of them leaves every one of the user's files as it was.
int Publish(const BalArgs& args, const BalSolveOptions& options, const BalProblem& bal, const Summary& summary,
            double read_time, const nlohmann::json* online_steps) {
  const SolveOptions& solve = options.solve;
  const char* kCmd = "bal";
  // Printed with --quiet too: it drops the progress, not the result.
  for (const std::string& w : summary.warnings) std::cout << "warning: " << w << "\n";
  std::cout << summary.BriefReport() << std::endl;
  if (!summary.IsSolutionUsable()) {
    PrintError(kCmd, summary.method + " failed: " + summary.message + " (no output written)");
    return 1;
  }
  FileTransaction outputs;
  Status s;
  if (s.ok() && !args.output.empty()) s = WriteBal(bal, args.output, &outputs);
  if (s.ok() && !args.ply.empty()) s = WritePly(bal, args.ply, &outputs);
  nlohmann::json covariance;
  if (s.ok() && !args.covariance.empty()) {
    // At the refined estimate, in the gauge of the held cameras (whichever
    // solver ran: the online one leaves only the estimate).
    Problem problem;
    const BalProblemIds ids = AddBalToProblem(bal, options.kernel, &problem);
    for (int c : options.constant_cameras) problem.SetConstant(ids.cameras[c], true);
    s = StageCovariance(problem, *ParseCovarianceGauge(args.covariance_gauge), solve.num_threads, args.covariance,
                        &outputs, &covariance);
  }
  if (s.ok() && !args.report.empty()) {
    nlohmann::json j = SummaryToJson(summary);
    j["input"] = args.input;
    j["solver"] = MethodName(solve.method);
    j["loss"] = args.loss;
    j["loss_scale"] = args.loss_scale;
    j["linear_solver"] = LinearSolverTypeName(solve.linear_solver.type);
    j["paper_preset"] = solve.paper_preset;
    j["num_cameras"] = bal.num_cameras();
    j["num_points"] = bal.num_points();
    j["num_observations"] = bal.num_observations();
    j["constant_cameras"] = args.constant_cameras;
    j["read_time_s"] = read_time;
    if (online_steps != nullptr) j["online_steps"] = *online_steps;
    if (!covariance.is_null()) j["covariance"] = covariance;
    s = outputs.AddText(args.report, j.dump(2) + "\n");
  }
  if (s.ok() && !args.plot.empty()) {
    std::string csv;
    if (online_steps != nullptr) {
      std::vector<OnlineRow> rows;
      for (const nlohmann::json& step : *online_steps) {
        rows.push_back({step.at("step").get<int>(), step.at("camera").get<int>(), step.at("cost").get<double>(),
                        step.at("rho").get<double>(), step.at("radius").get<double>(),
                        step.at("time_s").get<double>(), step.at("accepted").get<bool>(),
                        step.at("relinearized").get<bool>()});
      }
      csv = UpdatesCsv("camera", rows);
    } else {
      csv = IterationsCsv(summary);
    }
    s = StagePlot(args.plot_tool, {csv}, args.plot, &outputs);
    if (s.ok()) s = outputs.AddText(PlotCsvPath(args.plot), csv);
  }
  return CommitOutputs(kCmd, s, &outputs);
}

// RISE or iSAM fed camera by camera: one line per camera, and each step for the report.
FeedCallback OnlineProgress(const BalArgs& args, nlohmann::json* steps) {
  *steps = nlohmann::json::array();
  return [&args, steps](const FeedStep& s) {
    const UpdateSummary& u = s.update;
    if (!args.quiet) {
      std::printf("%5d  %s %5d  +%d variables +%d factors  %d/%d retriangulated  cost %.6e  %s rho %9.3g radius %9.3g  "
                  "%s%d relinearized, %d points eliminated, %d moved%s  %.3f s\n",
                  s.step, s.item < 0 ? "final " : "camera", s.item, u.new_variables, u.new_factors, s.retriangulated,
                  s.retriangulation_visited, 0.5 * u.objective, u.accepted ? "accepted" : "rejected", u.rho, u.radius,
                  u.relinearized ? "all " : "", u.relinearized ? u.factors_linearized : u.variables_relinearized,
                  u.points_eliminated, u.variables_moved, u.local_step ? " (local)" : "",
                  u.time_s + s.retriangulate_time_s + s.register_time_s);
      std::fflush(stdout);
    }
    steps->push_back({{"step", s.step},
                      {"camera", s.item},
                      {"new_variables", u.new_variables},
                      {"new_factors", u.new_factors},
                      {"cost", 0.5 * u.objective},
                      {"accepted", u.accepted},
                      {"rho", u.rho},
                      {"radius", u.radius},
                      {"step_kind", StepKindName(u.step_kind)},
                      {"relinearized", u.relinearized},
                      {"variables_relinearized", u.variables_relinearized},
                      {"factors_linearized", u.factors_linearized},
                      {"points_eliminated", u.points_eliminated},
                      {"points_folded", u.points_folded},
                      {"root_refactored", u.root_refactored},
                      {"local_step", u.local_step},
                      {"local_variables", u.local_variables},
                      {"variables_moved", u.variables_moved},
                      {"factors_evaluated", u.factors_evaluated},
                      {"rows_touched", u.rows_touched},
                      {"retriangulated", s.retriangulated},
                      {"retriangulation_visited", s.retriangulation_visited},
                      {"retriangulate_time_s", s.retriangulate_time_s},
                      {"register_time_s", s.register_time_s},
                      {"time_s", u.time_s},
                      {"linearize_time_s", u.linearize_time_s},
                      {"factor_time_s", u.factor_time_s},
                      {"eliminate_time_s", u.eliminate_time_s},
                      {"root_time_s", u.root_time_s},
                      {"solve_time_s", u.solve_time_s},
                      {"evaluate_time_s", u.evaluate_time_s},
                      {"failed", u.failed}});
  };
}

int RunBal(BalArgs args) {
  const char* kCmd = "bal";
  Result<LossType> loss = ParseLossType(args.loss);
  if (!loss.ok()) {
    PrintError(kCmd, loss.status().message());
    return 2;
  }
  RobustKernel kernel;
  kernel.type = *loss;
  kernel.scale = args.loss_scale;
  if (Status s = kernel.Validate(); !s.ok()) {
    PrintError(kCmd, "--loss-scale " + std::to_string(args.loss_scale) + ": must be finite and > 0");
    return 2;
  }
  if (!args.plot.empty()) {
    if (const int code = PreparePlot(kCmd, args.plot, "plot_run.py", &args.plot_tool); code != 0) return code;
  }
  if (Result<CovarianceGauge> g = ParseCovarianceGauge(args.covariance_gauge); !g.ok()) {
    PrintError(kCmd, g.status().message());
    return 2;
  }
  if (!OutputsWritable(kCmd, {{"--output", args.output},
                              {"--ply", args.ply},
                              {"--report", args.report},
                              {"--covariance", args.covariance},
                              {"--plot", args.plot},
                              {"--plot", PlotCsvPath(args.plot)}})) {
    return 1;
  }
  Result<Method> method = ParseMethod(args.solver);
  if (!method.ok()) {
    PrintError(kCmd, "--solver: " + method.status().message());
    return 2;
  }
  BalSolveOptions options;
  options.solve.method = *method;
  options.solve.paper_preset = args.paper_preset;
  options.solve.max_iterations = args.paper_preset && !args.max_iterations_given ? 500 : args.max_iterations;
  options.solve.num_threads = args.threads;
  options.kernel = kernel;
  options.constant_cameras = args.constant_cameras;
  if (args.linear_solver == "sparse-qr") {
    options.solve.linear_solver.type = LinearSolverType::kSparseQr;
  } else if (args.linear_solver != "schur") {
    PrintError(kCmd, "--linear-solver '" + args.linear_solver + "': expected schur or sparse-qr");
    return 2;
  }

  Timer timer;
  Result<BalProblem> bal = ReadBal(args.input);
  if (!bal.ok()) {
    PrintError(kCmd, bal.status().message());
    return 1;
  }
  for (int c : args.constant_cameras) {
    if (c < 0 || c >= bal->num_cameras()) {
      PrintError(kCmd, "--constant-cameras " + std::to_string(c) + ": " + args.input + " has " +
                           std::to_string(bal->num_cameras()) + " cameras");
      return 2;
    }
  }
  const double read_time = timer.ElapsedSeconds();
  if (IsIncremental(options.solve.method)) {
    if (!args.quiet) {
      std::cout << "rise bal: " << args.input << ": " << bal->num_cameras() << " cameras, " << bal->num_points()
                << " points, " << bal->num_observations() << " observations (read in " << read_time << " s)\n"
                << "solver " << args.solver << " (camera by camera, relinearizing "
                << "what moved"
                << (args.relinearize_every > 0 ? ", and everything every " + std::to_string(args.relinearize_every) + " cameras"
                                               : std::string())
                << (args.local.local_cameras > 0
                        ? "; local steps on the new camera and " + std::to_string(args.local.local_cameras) +
                              " neighbours, global every " + std::to_string(args.local.global_step_every)
                        : std::string())
                << ", then up to " << args.final_relinearizations << " final batch dog-leg iterations), loss "
                << args.loss << " (scale " << args.loss_scale << "), threads " << args.threads << std::endl;
    }
    options.online.incremental.relinearize_every = args.relinearize_every;
    args.local.ApplyTo(&options.online.incremental);
    options.online.final_relinearizations = args.final_relinearizations;
    options.online.retriangulate = args.retriangulate;
    nlohmann::json steps;
    options.online.progress = OnlineProgress(args, &steps);
    const Summary summary = Solve(options, &*bal);  // on failure the estimate is not written (Publish checks).
    return Publish(args, options, *bal, summary, read_time, &steps);
  }
  if (!args.quiet) {
    std::cout << "rise bal: " << args.input << ": " << bal->num_cameras() << " cameras, " << bal->num_points()
              << " points, " << bal->num_observations() << " observations (read in " << read_time << " s)\n"
              << "solver " << args.solver << ", loss " << args.loss << " (scale " << args.loss_scale
              << "), threads " << args.threads << ", linear solver "
              << LinearSolverTypeName(options.solve.linear_solver.type)
              << "\n"
              << IterationTableHeader() << std::endl;
  }
  if (!args.quiet) {
    options.solve.callback = [](const IterationRecord& r) {
      std::cout << IterationTableRow(r) << std::endl;
      return true;
    };
  }
  const Summary summary = Solve(options, &*bal);
  return Publish(args, options, *bal, summary, read_time, nullptr);
}
}  // namespace

void RegisterBal(CLI::App* app, int* exit_code) {
  auto args = std::make_shared<BalArgs>();
  args->threads = DefaultThreads();
  CLI::App* cmd = app->add_subcommand("bal", "Refine a BAL problem (plain text or .bz2) in batch");
  cmd->add_option("INPUT", args->input, "BAL file (text or bzip2)")->required();
  cmd->add_option("--solver", args->solver,
                  "dogleg | gn | lm | ceres-lm | ceres-dogleg (batch) | rise | isam (camera by camera)")
      ->check(CLI::IsMember({"dogleg", "gn", "lm", "ceres-lm", "ceres-dogleg", "rise", "isam"}))
      ->capture_default_str();
  cmd->add_option("--relinearize-every", args->relinearize_every,
                  "rise/isam: also relinearize everything every N cameras (0: only what moved)")
      ->check(CLI::Range(0, 1 << 30))
      ->capture_default_str();
  args->local.Register(cmd, "rise/isam: ", "camera");
  cmd->add_option("--final-relinearizations", args->final_relinearizations,
                  "rise/isam: at most this many relinearization steps after the last camera")
      ->check(CLI::Range(0, 1 << 30))
      ->capture_default_str();
  cmd->add_flag("!--no-retriangulate",
                args->retriangulate,
                "rise/isam: do not move points to a better triangulation before each step");
  cmd->add_option("--loss", args->loss, "none | huber | pseudo-huber | cauchy")
      ->check(CLI::IsMember({"none", "huber", "pseudo-huber", "cauchy"}))
      ->capture_default_str();
  cmd->add_option("--loss-scale", args->loss_scale, "robust kernel scale b, in pixels")->capture_default_str();
  CLI::Option* max_it = cmd->add_option("--max-iterations", args->max_iterations, "k_max")
                            ->check(CLI::NonNegativeNumber)
                            ->capture_default_str();
  cmd->add_flag("--paper-preset",
                args->paper_preset,
                "the paper's settings: Delta_0 = 1, eps1 = eps2 = eps3 = 0.01, k_max = 500 (unless --max-iterations), "
                "lambda_0 = 1e-6, no Jacobian scaling");
  cmd->add_option("--threads", args->threads, "threads (results are deterministic per count)")
      ->check(CLI::Range(1, 1024))
      ->capture_default_str();
  cmd->add_option("--linear-solver", args->linear_solver, "schur | sparse-qr")->capture_default_str();
  cmd->add_option("--constant-cameras", args->constant_cameras, "camera indices held constant (gauge)")
      ->delimiter(',');
  cmd->add_option("--output", args->output, "write the refined problem as BAL");
  cmd->add_option("--ply", args->ply, "write points and camera centres as PLY");
  cmd->add_option("--report", args->report, "write a JSON report");
  cmd->add_option("--covariance", args->covariance,
                  "write the marginal covariance of every free camera (9x9) and point (3x3) at the estimate as JSON");
  cmd->add_option("--covariance-gauge", args->covariance_gauge,
                  "constant: held by --constant-cameras (two fix BA's 7-DoF similarity) | min-norm: pseudo-inverse "
                  "(dense, small problems)")
      ->capture_default_str();
  cmd->add_option("--plot", args->plot,
                  "draw cost and |gradient| per iteration (online: cost and time per camera) as .svg or .png, "
                  "with the data as CSV beside it (needs python3 with matplotlib)");
  cmd->add_flag("--quiet", args->quiet, "no progress (header and per-iteration table); the result line stays");
  cmd->callback([args, exit_code, max_it] {
    args->max_iterations_given = max_it->count() > 0;
    *exit_code = RunBal(*args);
  });
}

void RegisterGenerateBal(CLI::App* app, int* exit_code) {
  auto options = std::make_shared<SyntheticBalOptions>();
  auto output = std::make_shared<std::string>();
  auto truth = std::make_shared<std::string>();
  CLI::App* cmd = app->add_subcommand("generate-bal", "Write a synthetic BAL problem with known ground truth");
  cmd->add_option("OUTPUT", *output, "BAL file to write")->required();
  cmd->add_option("--truth", *truth, "also write the noise-free ground truth as BAL");
  cmd->add_option("--cameras", options->num_cameras)->capture_default_str();
  cmd->add_option("--points", options->num_points)->capture_default_str();
  cmd->add_option("--noise", options->pixel_noise, "pixel noise sigma")->capture_default_str();
  cmd->add_option("--outliers", options->outlier_fraction, "fraction of gross outliers")->capture_default_str();
  cmd->add_option("--seed", options->seed)->capture_default_str();
  cmd->callback([=] {
    if (Status v = options->Validate(); !v.ok()) {
      PrintError("generate-bal", v.message());
      *exit_code = 2;
      return;
    }
    if (!OutputsWritable("generate-bal", {{"OUTPUT", *output}, {"--truth", *truth}})) {
      *exit_code = 1;
      return;
    }
    const SyntheticBal scene = MakeSyntheticBal(*options);
    FileTransaction outputs;  // both files or neither
    Status s = WriteBal(scene.problem, *output, &outputs);
    if (s.ok() && !truth->empty()) s = WriteBal(scene.truth, *truth, &outputs);
    *exit_code = CommitOutputs("generate-bal", s, &outputs);
  });
}

}  // namespace rise::app
