// SPDX-License-Identifier: BSD-3-Clause
// rise spheres: the paper's Sec. VI experiment (Tables I and II) on freshly
// generated sphere2500 instances.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <iterator>
#include <limits>
#include <memory>
#include <set>
#include <sstream>
#include <string>
#include <unistd.h>
#include <vector>

#include "rise/io/atomic_file.h"
#include "rise/io/sphere_generator.h"
#include "rise/online/solve.h"

#include "commands.h"
#include "external_tool.h"

namespace rise::app {
namespace {

namespace fs = std::filesystem;

constexpr const char* kCmd = "spheres";

// The paper's numbers (Tables I and II, 1000 instances, Xeon X5660).
struct Reference {
  double objective[3];  // mean, median, std
  double time_s[3];
  double iterations[3];  // batch only (NaN otherwise)
  int count;             // iteration-limit interrupts (batch) or early-termination failures (incremental)
};
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

struct MethodInfo {
  Method method;
  const char* name;
  Reference paper;
  const char* key() const { return MethodName(method); }
  bool incremental() const { return IsIncremental(method); }
};

const MethodInfo kMethods[] = {
    {Method::kDogLeg, "Powell's Dog-Leg", {{8.285e3, 8.282e3, 71.40}, {16.06, 15.73, 1.960}, {34.48, 34, 4.171}, 0}},
    {Method::kGaussNewton, "Gauss-Newton", {{4.544e6, 3.508e6, 4.443e6}, {226.2, 226.0, 2.028}, {499.9, 500, 2.500}, 998}},
    {Method::kLevenbergMarquardt,
     "Levenberg-Marquardt",
     {{9.383e3, 8.326e3, 2.650e3}, {126.7, 127.0, 43.51}, {338.2, 328, 138.9}, 311}},
    {Method::kRise, "RISE", {{9.292e3, 9.180e3, 5.840e2}, {50.21, 50.18, 0.13}, {kNaN, kNaN, kNaN}, 0}},
    {Method::kIsam, "iSAM", {{6.904e11, 1.811e4, 1.242e13}, {42.97, 42.95, 0.13}, {kNaN, kNaN, kNaN}, 586}},
};
constexpr int kPaperInstances = 1000;

const MethodInfo* FindMethod(const std::string& key) {
  for (const MethodInfo& m : kMethods) {
    if (key == m.key()) return &m;
  }
  return nullptr;
}

struct SpheresArgs {
  int instances = 1;
  std::uint64_t seed = 1;
  int threads = 1;
  std::vector<std::string> methods = {"dogleg", "gn", "lm", "rise", "isam"};
  int steps = 50;
  int slices = 50;
  std::string loss = "pseudo-huber";
  double loss_scale = 0.5;
  int relinearize_every = 100;
  std::string robustification = "sqrt-cost";
  std::string incremental_robustification = "sqrt-cost";
  // iSAM 1.6, which the paper ran, updates poses as Euler angles; that is
  // what makes its iSAM stop early, so the reproduction defaults to it.
  std::string parametrization = "euler";
  bool final_relinearize = true;
  std::string report, csv, markdown, plot, write_instances;
};

// mean, median, sample standard deviation (n - 1; 0 for one value) of the
// values; NaN for none.
struct Stats {
  double mean = kNaN, median = kNaN, std = kNaN;
  int n = 0;
};

Stats Describe(std::vector<double> v) {
  Stats s;
  s.n = static_cast<int>(v.size());
  if (v.empty()) return s;
  std::sort(v.begin(), v.end());
  double sum = 0.0;
  for (double x : v) sum += x;
  s.mean = sum / v.size();
  const size_t h = v.size() / 2;
  s.median = v.size() % 2 == 1 ? v[h] : 0.5 * (v[h - 1] + v[h]);
  double ss = 0.0;
  for (double x : v) ss += (x - s.mean) * (x - s.mean);
  s.std = v.size() > 1 ? std::sqrt(ss / (v.size() - 1)) : 0.0;
  return s;
}

nlohmann::json StatsJson(const Stats& s) {
  auto num = [](double x) { return std::isfinite(x) ? nlohmann::json(x) : nlohmann::json(nullptr); };
  return {{"mean", num(s.mean)}, {"median", num(s.median)}, {"std", num(s.std)}};
}

// One (instance, method) result.
struct Row {
  int instance = 0;
  std::uint64_t seed = 0;
  PoseGraphRun run;
};

struct MethodResults {
  const MethodInfo* info = nullptr;
  std::vector<Row> rows;  // one per instance, in order

  int failures() const {
    return static_cast<int>(std::count_if(rows.begin(), rows.end(), [](const Row& r) { return r.run.failed; }));
  }
  int interrupts() const {
    return static_cast<int>(std::count_if(rows.begin(), rows.end(), [](const Row& r) { return r.run.interrupted; }));
  }
  // Statistics over the instances that did not fail (the paper's Table II rule).
  Stats Of(double PoseGraphRun::*field) const {
    std::vector<double> v;
    for (const Row& r : rows) {
      if (!r.run.failed && std::isfinite(r.run.*field)) v.push_back(r.run.*field);
    }
    return Describe(v);
  }
  Stats Iterations() const {
    std::vector<double> v;
    for (const Row& r : rows) {
      if (!r.run.failed) v.push_back(r.run.iterations);
    }
    return Describe(v);
  }
};

std::string Num(double x) {
  if (!std::isfinite(x)) return "-";
  char buf[32];
  const double a = std::abs(x);
  if (a != 0.0 && (a >= 1e5 || a < 1e-2)) {
    std::snprintf(buf, sizeof(buf), "%.4g", x);
  } else if (a >= 100.0) {
    std::snprintf(buf, sizeof(buf), "%.1f", x);
  } else {
    std::snprintf(buf, sizeof(buf), "%.4g", x);
  }
  return buf;
}

std::string CountOf(int count, int total) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%d of %d (%.1f%%)", count, total, total > 0 ? 100.0 * count / total : 0.0);
  return buf;
}

// Tables I and II in markdown, each measured statistic beside the paper's.
std::string Tables(const std::vector<MethodResults>& results, int instances, const std::string& setup) {
  std::ostringstream md;
  bool any_batch = false, any_incremental = false;
  for (const MethodResults& m : results) (m.info->incremental() ? any_incremental : any_batch) = true;
  const char* kStat[3] = {"mean", "median", "std"};
  auto pick = [](const Stats& s, int k) { return k == 0 ? s.mean : k == 1 ? s.median : s.std; };
  md << "## rise spheres: " << instances << " instance" << (instances == 1 ? "" : "s") << " (" << setup << ")\n\n"
     << "Objective S = sum of pseudo-Huber C over whitened scalar residuals (no 1/2). Statistics over the "
        "instances that did not fail; paper: "
     << kPaperInstances << " instances, Xeon X5660 2.8 GHz.\n\n";
  if (any_batch) {
    md << "### Table I: batch methods\n\n"
       << "| method | statistic | objective S | time (s) | iterations | paper S | paper time (s) | paper iterations |\n"
       << "|---|---|---|---|---|---|---|---|\n";
    for (const MethodResults& m : results) {
      if (m.info->incremental()) continue;
      const Stats obj = m.Of(&PoseGraphRun::objective);
      const Stats time = m.Of(&PoseGraphRun::time_s);
      const Stats it = m.Iterations();
      for (int k = 0; k < 3; ++k) {
        md << "| " << (k == 0 ? m.info->name : "") << " | " << kStat[k] << " | " << Num(pick(obj, k)) << " | "
           << Num(pick(time, k)) << " | " << Num(pick(it, k)) << " | " << Num(m.info->paper.objective[k]) << " | "
           << Num(m.info->paper.time_s[k]) << " | " << Num(m.info->paper.iterations[k]) << " |\n";
      }
      md << "| | iteration-limit interrupts | " << CountOf(m.interrupts(), instances) << " | | | "
         << CountOf(m.info->paper.count, kPaperInstances) << " | | |\n";
      if (m.failures() > 0) {
        md << "| | numerical failures | " << CountOf(m.failures(), instances) << " | | | | | |\n";
      }
    }
    md << "\n";
  }
  if (any_incremental) {
    md << "### Table II: incremental methods\n\n"
       << "| method | statistic | objective S | time (s) | S after a final relinearization | paper S | paper time (s) "
          "|\n"
       << "|---|---|---|---|---|---|---|\n";
    for (const MethodResults& m : results) {
      if (!m.info->incremental()) continue;
      const Stats obj = m.Of(&PoseGraphRun::objective);
      const Stats time = m.Of(&PoseGraphRun::time_s);
      const Stats relin = m.Of(&PoseGraphRun::objective_relinearized);
      for (int k = 0; k < 3; ++k) {
        md << "| " << (k == 0 ? m.info->name : "") << " | " << kStat[k] << " | " << Num(pick(obj, k)) << " | "
           << Num(pick(time, k)) << " | " << Num(pick(relin, k)) << " | " << Num(m.info->paper.objective[k]) << " | "
           << Num(m.info->paper.time_s[k]) << " |\n";
      }
      md << "| | early-termination failures | " << CountOf(m.failures(), instances) << " | | | "
         << CountOf(m.info->paper.count, kPaperInstances) << " | |\n";
    }
    md << "\n";
  }
  return md.str();
}

std::string CsvText(const std::vector<MethodResults>& results, int instances) {
  std::ostringstream csv;
  csv << "instance,seed,method,objective,initial_objective,objective_relinearized,time_s,iterations,interrupted,"
         "failed,termination\n";
  char buf[512];
  for (int k = 0; k < instances; ++k) {
    for (const MethodResults& m : results) {
      const Row& r = m.rows[k];
      std::snprintf(buf,
                    sizeof(buf),
                    "%d,%llu,%s,%.17g,%.17g,%.17g,%.6f,%d,%d,%d,%s\n",
                    r.instance,
                    static_cast<unsigned long long>(r.seed),
                    m.info->key(),
                    r.run.objective,
                    r.run.initial_objective,
                    r.run.objective_relinearized,
                    r.run.time_s,
                    r.run.iterations,
                    r.run.interrupted ? 1 : 0,
                    r.run.failed ? 1 : 0,
                    r.run.termination.c_str());
      csv << buf;
    }
  }
  return csv.str();
}

nlohmann::json JsonNumber(double x) { return std::isfinite(x) ? nlohmann::json(x) : nlohmann::json(nullptr); }

nlohmann::json ReportJson(const SpheresArgs& args,
                          const SphereOptions& sphere,
                          const PoseGraphSolveOptions& solve,
                          const std::vector<MethodResults>& results,
                          int num_edges) {
  nlohmann::json j;
  j["instances"] = args.instances;
  j["seed"] = args.seed;
  j["settings"] = {
      {"steps", sphere.steps},
      {"slices", sphere.slices},
      {"num_poses", sphere.steps * sphere.slices},
      {"num_edges", num_edges},
      {"radius", sphere.radius},
      {"start_radius", sphere.start_radius},
      {"sigmas_xyz_ypr", sphere.sigmas},
      {"loop_closures", sphere.loop_closures},
      {"rng", "std::mt19937_64(seed + instance) + std::normal_distribution"},
      {"loss", args.loss},
      {"loss_scale", args.loss_scale},
      {"kernel_mode", "per-component"},
      {"robustification", RobustificationName(solve.solve.robustification)},
      {"incremental_robustification", RobustificationName(solve.incremental.robustification)},
      {"incremental_parametrization", PoseParametrizationName(solve.pose_parametrization)},
      {"batch_preset", "paper"},
      {"relinearize_every", solve.incremental.relinearize_every},
      {"initial_radius", solve.incremental.initial_radius},
      {"incremental_init", "predict"},
      {"final_relinearize", args.final_relinearize},
      {"threads", args.threads},
      {"methods", args.methods},
      {"gauge", "pose 0 constant"},
  };
  nlohmann::json methods = nlohmann::json::object();
  for (const MethodResults& m : results) {
    nlohmann::json mj;
    mj["name"] = m.info->name;
    mj["kind"] = m.info->incremental() ? "incremental" : "batch";
    mj["completed"] = m.Of(&PoseGraphRun::objective).n;
    mj["objective"] = StatsJson(m.Of(&PoseGraphRun::objective));
    mj["time_s"] = StatsJson(m.Of(&PoseGraphRun::time_s));
    mj["iterations"] = StatsJson(m.Iterations());
    if (m.info->incremental()) mj["objective_relinearized"] = StatsJson(m.Of(&PoseGraphRun::objective_relinearized));
    mj["interrupts"] = m.interrupts();
    mj["failures"] = m.failures();
    const Reference& p = m.info->paper;
    nlohmann::json paper = {
        {"instances", kPaperInstances},
        {"objective", {{"mean", p.objective[0]}, {"median", p.objective[1]}, {"std", p.objective[2]}}},
        {"time_s", {{"mean", p.time_s[0]}, {"median", p.time_s[1]}, {"std", p.time_s[2]}}}};
    if (m.info->incremental()) {
      paper["failures"] = p.count;
    } else {
      paper["iterations"] = {{"mean", p.iterations[0]}, {"median", p.iterations[1]}, {"std", p.iterations[2]}};
      paper["interrupts"] = p.count;
    }
    mj["paper"] = paper;
    nlohmann::json per = nlohmann::json::array();
    for (const Row& r : m.rows) {
      per.push_back({{"instance", r.instance},
                     {"seed", r.seed},
                     {"objective", JsonNumber(r.run.objective)},
                     {"initial_objective", JsonNumber(r.run.initial_objective)},
                     {"objective_relinearized", JsonNumber(r.run.objective_relinearized)},
                     {"time_s", r.run.time_s},
                     {"iterations", r.run.iterations},
                     {"interrupted", r.run.interrupted},
                     {"failed", r.run.failed},
                     {"termination", r.run.termination},
                     {"message", r.run.message}});
    }
    mj["per_instance"] = per;
    methods[m.info->key()] = mj;
  }
  j["methods"] = methods;
  return j;
}

int RunSpheres(const SpheresArgs& args) {
  // ---- usage checks (exit 2) ----
  std::set<std::string> seen;
  std::vector<const MethodInfo*> methods;
  for (const std::string& key : args.methods) {
    const MethodInfo* m = FindMethod(key);
    if (m == nullptr) {
      PrintError(kCmd, "--methods: unknown method '" + key + "': expected dogleg, gn, lm, rise or isam");
      return 2;
    }
    if (!seen.insert(key).second) {
      PrintError(kCmd, "--methods: '" + key + "' is listed twice");
      return 2;
    }
    methods.push_back(m);
  }
  if (methods.empty()) {
    PrintError(kCmd, "--methods: expected at least one of dogleg, gn, lm, rise, isam");
    return 2;
  }
  SphereOptions sphere;
  sphere.steps = args.steps;
  sphere.slices = args.slices;
  if (Status s = sphere.Validate(); !s.ok()) {
    PrintError(kCmd, "--steps / --slices: " + s.message());
    return 2;
  }
  Result<LossType> loss = ParseLossType(args.loss);
  if (!loss.ok()) {
    PrintError(kCmd, "--loss: " + loss.status().message());
    return 2;
  }
  PoseGraphSolveOptions solve;
  solve.kernel = RobustKernel{*loss, args.loss_scale, KernelMode::kPerComponent};
  if (Status s = solve.kernel.Validate(); !s.ok()) {
    PrintError(kCmd, "--loss-scale " + Num(args.loss_scale) + ": must be finite and > 0");
    return 2;
  }
  Result<Robustification> batch_how = ParseRobustification(args.robustification);
  Result<Robustification> incremental_how = ParseRobustification(args.incremental_robustification);
  if (!batch_how.ok() || !incremental_how.ok()) {
    PrintError(kCmd, (batch_how.ok() ? incremental_how : batch_how).status().message());
    return 2;
  }
  solve.solve.robustification = *batch_how;
  solve.incremental.robustification = *incremental_how;
  Result<PoseParametrization> parametrization = ParsePoseParametrization(args.parametrization);
  if (!parametrization.ok()) {
    PrintError(kCmd, "--parametrization: " + parametrization.status().message());
    return 2;
  }
  solve.pose_parametrization = *parametrization;
  solve.solve.paper_preset = true;
  solve.incremental.relinearize_every = args.relinearize_every;
  solve.incremental.initial_radius = 1.0;
  solve.final_relinearize = args.final_relinearize;
  solve.solve.num_threads = args.threads;
  // ---- environment checks (exit 1), before hours of work ----
  PlotTool plot;
  if (!args.plot.empty()) {
    if (const int code = PreparePlot(kCmd, args.plot, "plot_spheres.py", &plot); code != 0) return code;
  }
  if (!OutputsWritable(kCmd, {{"--report", args.report}, {"--csv", args.csv}, {"--plot", args.plot}})) return 1;
  FileTransaction outputs;
  if (!args.write_instances.empty()) {
    std::error_code ec;
    fs::create_directories(args.write_instances, ec);
    if (ec || !fs::is_directory(args.write_instances)) {
      PrintError(kCmd,
                 "--write-instances " + args.write_instances + ": cannot create the directory" +
                     (ec ? ": " + ec.message() : ""));
      return 1;
    }
  }

  // ---- the experiment ----
  std::vector<MethodResults> results;
  for (const MethodInfo* m : methods) results.push_back(MethodResults{m, {}});
  char setup[256];
  std::snprintf(setup,
                sizeof(setup),
                "%d poses: %d per turn x %d turns; pseudo-Huber b = %g per component; seeds %llu..%llu; "
                "relinearize every %d; threads %d",
                sphere.steps * sphere.slices,
                sphere.steps,
                sphere.slices,
                args.loss_scale,
                static_cast<unsigned long long>(args.seed),
                static_cast<unsigned long long>(args.seed + args.instances - 1),
                args.relinearize_every,
                args.threads);
  std::cerr << "rise spheres: " << setup << "; batch robustification " << args.robustification << ", incremental "
            << args.incremental_robustification << ", incremental parametrization " << args.parametrization
            << std::endl;
  int num_edges = 0;
  for (int k = 0; k < args.instances; ++k) {
    sphere.seed = args.seed + static_cast<std::uint64_t>(k);
    const SphereInstance instance = GenerateSphereInstance(sphere);
    num_edges = instance.graph.num_edges();
    if (!args.write_instances.empty()) {
      const fs::path base = fs::path(args.write_instances) / ("sphere_seed" + std::to_string(sphere.seed));
      PoseGraph truth = instance.graph;
      truth.poses = instance.ground_truth;
      Status s = WritePoseGraphEdge3(instance.graph, base.string() + ".txt", true, &outputs);
      if (s.ok()) s = WritePoseGraphEdge3(truth, base.string() + "_groundtruth.txt", true, &outputs);
      if (!s.ok()) {
        PrintError(kCmd, s.message() + " (no output written)");
        return 1;
      }
    }
    std::ostringstream line;
    line << "[" << (k + 1) << "/" << args.instances << "] seed " << sphere.seed << ":";
    for (MethodResults& m : results) {
      PoseGraphSolveOptions o = solve;
      o.solve.method = m.info->method;
      Result<PoseGraphRun> run = Solve(o, instance.graph);
      if (!run.ok()) {
        PrintError(kCmd, std::string(m.info->key()) + ": " + run.status().message());
        return 1;
      }
      char buf[160];
      std::snprintf(buf,
                    sizeof(buf),
                    " %s S=%s %.2fs %d%s%s;",
                    m.info->key(),
                    Num(run->objective).c_str(),
                    run->time_s,
                    run->iterations,
                    m.info->incremental() ? " updates" : " it",
                    run->failed        ? " FAILED"
                    : run->interrupted ? " (k_max)"
                                       : "");
      line << buf;
      // Neither is reported: dropping them keeps 1000 instances' memory flat
      // (the per-update records alone would be ~0.5 GB).
      run->estimate.clear();
      run->summary = Summary();
      m.rows.push_back(Row{k, sphere.seed, std::move(*run)});
    }
    std::cerr << line.str() << std::endl;
  }

  const std::string tables = Tables(results, args.instances, setup);
  std::cout << tables << std::flush;

  // ---- outputs, all or nothing ----
  const std::string csv_text = CsvText(results, args.instances);
  Status s;
  if (s.ok() && !args.report.empty()) {
    s = outputs.AddText(args.report, ReportJson(args, sphere, solve, results, num_edges).dump(2) + "\n");
  }
  if (s.ok() && !args.csv.empty()) s = outputs.AddText(args.csv, csv_text);
  if (s.ok() && !args.markdown.empty()) s = outputs.AddText(args.markdown, tables);
  if (s.ok() && !args.plot.empty()) s = StagePlot(plot, {csv_text}, args.plot, &outputs);
  return CommitOutputs(kCmd, s, &outputs);
}

}  // namespace

void RegisterSpheres(CLI::App* app, int* exit_code) {
  auto args = std::make_shared<SpheresArgs>();
  CLI::App* cmd = app->add_subcommand(
      "spheres", "The paper's Sec. VI experiment: batch and incremental methods on random sphere2500 instances");
  cmd->add_option("--instances", args->instances, "number of instances (the paper: 1000)")
      ->check(CLI::Range(1, 1000000))
      ->capture_default_str();
  cmd->add_option("--seed", args->seed, "instance k uses seed S + k")->capture_default_str();
  cmd->add_option("--threads", args->threads, "threads per solve (results are deterministic per count)")
      ->check(CLI::Range(1, 1024))
      ->capture_default_str();
  cmd->add_option("--methods", args->methods, "comma-separated: dogleg, gn, lm, rise, isam")
      ->delimiter(',')
      ->capture_default_str();
  cmd->add_option("--steps", args->steps, "poses per turn")->check(CLI::Range(1, 100000))->capture_default_str();
  cmd->add_option("--slices", args->slices, "turns")->check(CLI::Range(1, 100000))->capture_default_str();
  cmd->add_option("--loss", args->loss, "none | huber | pseudo-huber | cauchy (per whitened component)")
      ->check(CLI::IsMember({"none", "huber", "pseudo-huber", "cauchy"}))
      ->capture_default_str();
  cmd->add_option("--loss-scale", args->loss_scale, "kernel scale b (the paper: 0.5)")->capture_default_str();
  cmd->add_option("--relinearize-every", args->relinearize_every, "incremental relinearization period")
      ->check(CLI::Range(1, 1000000000))
      ->capture_default_str();
  cmd->add_option("--robustification", args->robustification, "how kernels enter the batch solvers: sqrt-cost | irls")
      ->check(CLI::IsMember({"sqrt-cost", "irls"}))
      ->capture_default_str();
  cmd->add_option("--incremental-robustification",
                  args->incremental_robustification,
                  "how kernels enter RISE / iSAM: sqrt-cost | irls")
      ->check(CLI::IsMember({"sqrt-cost", "irls"}))
      ->capture_default_str();
  cmd->add_option("--parametrization",
                  args->parametrization,
                  "RISE / iSAM poses: se3 | euler (iSAM 1.6's x, y, z, yaw, pitch, roll, additive; gimbal lock at "
                  "pitch +-90 deg); the batch methods always use se3")
      ->check(CLI::IsMember({"se3", "euler"}))
      ->capture_default_str();
  cmd->add_flag("!--no-final-relinearize",
                args->final_relinearize,
                "skip the extra Relinearize() after the last update (objective_relinearized)");
  cmd->add_option("--report", args->report, "write a JSON report");
  cmd->add_option("--csv", args->csv, "write one row per (instance, method)");
  cmd->add_option("--markdown", args->markdown, "write Tables I and II as markdown");
  cmd->add_option("--plot", args->plot, "render the results (.svg or .png; needs python3 with matplotlib)");
  cmd->add_option("--write-instances", args->write_instances, "save each instance (EDGE3 + ground truth) in DIR");
  cmd->callback([args, exit_code] { *exit_code = RunSpheres(*args); });
}

}  // namespace rise::app
