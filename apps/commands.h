// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_APPS_COMMANDS_H_
#define RISE_APPS_COMMANDS_H_

#include <cmath>
#include <filesystem>
#include <string>
#include <utility>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "rise/core/status.h"
#include "rise/io/atomic_file.h"
#include "rise/model/problem.h"
#include "rise/solve/covariance.h"
#include "rise/solve/incremental.h"
#include "rise/solve/summary.h"

namespace rise::app {

// Each subcommand registers its flags on `app` and returns the exit code
// through *exit_code once CLI11 has parsed the command line.
void RegisterBal(CLI::App* app, int* exit_code);
void RegisterBench(CLI::App* app, int* exit_code);
// `rise bench sfm`, under `bench` (both sfm commands: in rise-sfm.so).
void RegisterBenchSfm(CLI::App* bench, int* exit_code);
void RegisterGenerateBal(CLI::App* app, int* exit_code);
void RegisterSpheres(CLI::App* app, int* exit_code);
void RegisterPoseGraph(CLI::App* app, int* exit_code);
void RegisterSfm(CLI::App* app, int* exit_code);

// Real-valued checks that name what they expect; CLI11's PositiveNumber
// and NonNegativeNumber print a double's range as 309 digits.
inline CLI::Validator RealAbove(double bound, bool inclusive) {
  const std::string expected = std::string("a finite number ") + (inclusive ? ">= " : "> ") + CLI::detail::to_string(bound);
  return CLI::Validator(
      [bound, inclusive, expected](std::string& text) -> std::string {
        double v = 0.0;
        if (!CLI::detail::lexical_cast(text, v) || !std::isfinite(v) || (inclusive ? v < bound : v <= bound)) {
          return "expected " + expected + ", got " + text;
        }
        return std::string();
      },
      inclusive ? "NONNEGATIVE" : "POSITIVE");
}
inline CLI::Validator PositiveReal() { return RealAbove(0.0, false); }
inline CLI::Validator NonNegativeReal() { return RealAbove(0.0, true); }

// --local-cameras and --global-step-every, for the commands that run BA
// online (IncrementalOptions' fields of those names); `unit` is what the
// command calls a camera ("camera", "view"), `scope` prefixes the help.
struct LocalStepArgs {
  int local_cameras = IncrementalOptions().local_cameras;
  int global_step_every = IncrementalOptions().global_step_every;
  void Register(CLI::App* cmd, const std::string& scope, const std::string& unit) {
    cmd->add_option("--local-cameras", local_cameras,
                    scope + "each update steps on the new " + unit + ", this many older ones sharing the most points "
                    "with it, and their points (0: every update steps on every " + unit + ")")
        ->check(CLI::Range(0, 1 << 30))
        ->capture_default_str();
    cmd->add_option("--global-step-every", global_step_every,
                    scope + "with --local-cameras, every N-th update steps on every " + unit)
        ->check(CLI::Range(1, 1 << 30))
        ->capture_default_str();
  }
  void ApplyTo(IncrementalOptions* o) const {
    o->local_cameras = local_cameras;
    o->global_step_every = global_step_every;
  }
};

// JSON for a Summary (stable field names, documented in README.md).
nlohmann::json SummaryToJson(const Summary& summary);
// The per-iteration table, like Ceres's minimizer progress.
std::string IterationTableHeader();
std::string IterationTableRow(const IterationRecord& record);
// Mean, median and RMS of reprojection errors (pixels); zeros for none.
struct ErrorStats {
  double mean = 0.0, median = 0.0, rms = 0.0;
};
ErrorStats DescribeErrors(std::vector<double> errors);
// The --threads default: the hardware's threads (1 when unknown).
int DefaultThreads();
// Prints "rise <command>: error: <message>" to stderr.
void PrintError(const std::string& command, const std::string& message);
// The shared end of the commands that write files, so they all report a
// failure alike: commits `outputs` unless staging them failed (`staged`),
// prints the staging or commit error, and returns the exit code (0, or 1).
int CommitOutputs(const std::string& command, Status staged, FileTransaction* outputs);

// The data a --plot draws, as CSV (%.17g): one row per iteration of a batch
// solve (the report's `records` fields), or per online update: `step`, the
// camera or pose it added (`item_name`; -1 for a final batch iteration),
// `cost`, `accepted`, `rho`, `radius`, `relinearized`, `time_s`.
std::string IterationsCsv(const Summary& summary);
struct OnlineRow {
  int step = 0, item = 0;
  double cost = 0.0, rho = 0.0, radius = 0.0, time_s = 0.0;
  bool accepted = false, relinearized = false;
};
std::string UpdatesCsv(const std::string& item_name, const std::vector<OnlineRow>& rows);
// --plot FILE writes FILE.csv beside it: the data it shows (empty FILE: empty path).
std::string PlotCsvPath(const std::string& plot);

// --covariance FILE (rise bal, rise posegraph): "constant" | "min-norm".
Result<CovarianceGauge> ParseCovarianceGauge(const std::string& name);
// Marginal covariances of every free variable of `problem` at its estimate
// (rise/solve/covariance.h), staged as JSON at `path` with the other
// outputs; *report (unless null) gets what a --report lists of them. A
// singular information matrix fails here, so no output is written.
Status StageCovariance(const Problem& problem, CovarianceGauge gauge, int threads, const std::string& path,
                       FileTransaction* outputs, nlohmann::json* report);

// Checked before any input is read: each (option, path) with a non-empty path
// must be writable (CheckWritable). Prints the first failure and returns false.
bool OutputsWritable(const std::string& command, const std::vector<std::pair<std::string, std::string>>& outputs);

}  // namespace rise::app

#endif  // RISE_APPS_COMMANDS_H_
