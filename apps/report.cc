// SPDX-License-Identifier: BSD-3-Clause
#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <thread>

#include "commands.h"

namespace rise::app {

nlohmann::json SummaryToJson(const Summary& s) {
  nlohmann::json j;
  j["method"] = s.method;
  j["termination"] = TerminationTypeName(s.termination);
  j["message"] = s.message;
  j["warnings"] = s.warnings;
  j["initial_cost"] = s.initial_cost;
  j["final_cost"] = s.final_cost;
  j["iterations"] = s.iterations;
  j["accepted_steps"] = s.accepted_steps;
  j["linear_solves"] = s.linear_solves;
  j["num_threads"] = s.num_threads;
  j["wall_time_s"] = s.total_time_s;
  j["linearize_time_s"] = s.linearize_time_s;
  j["linear_solve_time_s"] = s.linear_solve_time_s;
  j["evaluate_time_s"] = s.evaluate_time_s;
  nlohmann::json records = nlohmann::json::array();
  for (const IterationRecord& r : s.records) {
    records.push_back({{"iteration", r.iteration},
                       {"cost", r.cost},
                       {"cost_change", r.cost_change},
                       {"gradient_max_norm", r.gradient_max_norm},
                       {"step_norm", r.step_norm},
                       {"radius", r.radius},
                       {"rho", r.rho},
                       {"accepted", r.accepted},
                       {"step_kind", StepKindName(r.step_kind)},
                       {"iteration_time_s", r.iteration_time_s},
                       {"cumulative_time_s", r.cumulative_time_s}});
  }
  j["records"] = records;
  return j;
}

std::string IterationTableHeader() {
  return "iter      cost          cost_change   |gradient|    |step|        radius/lambda  rho        acc  kind   "
         "iter_time  total_time";
}

std::string IterationTableRow(const IterationRecord& r) {
  char buf[256];
  std::snprintf(buf, sizeof(buf), "%4d  %13.6e  %12.5e  %12.5e  %12.5e  %12.5e  %10.3e  %-3s  %-5s  %8.3fs  %9.3fs",
                r.iteration, r.cost, r.cost_change, r.gradient_max_norm, r.step_norm, r.radius, r.rho,
                r.accepted ? "yes" : "no", StepKindName(r.step_kind), r.iteration_time_s, r.cumulative_time_s);
  return buf;
}

int DefaultThreads() {
  const unsigned n = std::thread::hardware_concurrency();
  return n == 0 ? 1 : static_cast<int>(n);
}

void PrintError(const std::string& command, const std::string& message) {
  std::cerr << "rise " << command << ": error: " << message << std::endl;
}

ErrorStats DescribeErrors(std::vector<double> errors) {
  ErrorStats s;
  if (errors.empty()) return s;
  std::sort(errors.begin(), errors.end());
  double sum = 0.0, ss = 0.0;
  for (double x : errors) sum += x, ss += x * x;
  s.mean = sum / errors.size();
  s.rms = std::sqrt(ss / errors.size());
  const size_t h = errors.size() / 2;
  s.median = errors.size() % 2 == 1 ? errors[h] : 0.5 * (errors[h - 1] + errors[h]);
  return s;
}

bool OutputsWritable(const std::string& command, const std::vector<std::pair<std::string, std::string>>& outputs) {
  for (const auto& [option, path] : outputs) {
    if (path.empty()) continue;
    if (Status s = CheckWritable(path); !s.ok()) {
      PrintError(command, option + ": " + s.message());
      return false;
    }
  }
  return true;
}

int CommitOutputs(const std::string& command, Status staged, FileTransaction* outputs) {
  if (staged.ok()) staged = outputs->Commit();
  if (!staged.ok()) {
    PrintError(command, staged.message() + " (no output written)");
    return 1;
  }
  return 0;
}

namespace {
std::string G(double v) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.17g", v);
  return buf;
}
}  // namespace

std::string IterationsCsv(const Summary& summary) {
  std::string csv =
      "iteration,cost,cost_change,gradient_max_norm,step_norm,radius,rho,accepted,step_kind,iteration_time_s,"
      "cumulative_time_s\n";
  for (const IterationRecord& r : summary.records) {
    csv += std::to_string(r.iteration) + "," + G(r.cost) + "," + G(r.cost_change) + "," + G(r.gradient_max_norm) +
           "," + G(r.step_norm) + "," + G(r.radius) + "," + G(r.rho) + "," + (r.accepted ? "1" : "0") + "," +
           StepKindName(r.step_kind) + "," + G(r.iteration_time_s) + "," + G(r.cumulative_time_s) + "\n";
  }
  return csv;
}

std::string UpdatesCsv(const std::string& item_name, const std::vector<OnlineRow>& rows) {
  std::string csv = "step," + item_name + ",cost,accepted,rho,radius,relinearized,time_s\n";
  for (const OnlineRow& r : rows) {
    csv += std::to_string(r.step) + "," + std::to_string(r.item) + "," + G(r.cost) + "," + (r.accepted ? "1" : "0") +
           "," + G(r.rho) + "," + G(r.radius) + "," + (r.relinearized ? "1" : "0") + "," + G(r.time_s) + "\n";
  }
  return csv;
}

std::string PlotCsvPath(const std::string& plot) {
  if (plot.empty()) return std::string();
  return std::filesystem::path(plot).replace_extension(".csv").string();
}

}  // namespace rise::app
