// SPDX-License-Identifier: BSD-3-Clause
// Marginal covariances, rise beside ceres::Covariance (SPARSE_QR) on the same
// problem, gauge and estimate, in one process: time, ratio and the worst
// block's relative difference (docs/benchmarks.md).
#include <malloc.h>

#include <algorithm>
#include <cstdio>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "rise/core/timer.h"
#include "rise/io/bal.h"
#include "rise/io/pose_graph.h"
#include "rise/solve/batch_solvers.h"
#include "rise/solve/ceres_reference.h"
#include "rise/solve/covariance.h"

namespace rise {
namespace {

RobustKernel Kernel(bool bal) {
  RobustKernel k;
  if (bal) {
    k.type = LossType::kPseudoHuber;
    k.scale = 1.0;
  }
  return k;
}

// Solves, then times both covariances of every free variable; false on failure.
bool Compare(const std::string& name, Problem* problem, int threads, bool ceres) {
  DogLegOptions d;
  d.settings.num_threads = threads;
  const Summary s = SolveDogLeg(d, problem);
  if (!s.IsSolutionUsable()) {
    std::fprintf(stderr, "%s: dog-leg failed: %s\n", name.c_str(), s.message.c_str());
    return false;
  }
  const std::vector<int> variables = CovarianceVariables(*problem);
  CovarianceOptions o;
  o.num_threads = threads;
  const Timer t_rise;
  Result<Covariance> c = ComputeCovariance(*problem, variables, o);
  const double rise_s = t_rise.ElapsedSeconds();
  if (!c.ok()) {
    std::fprintf(stderr, "%s: %s\n", name.c_str(), c.status().message().c_str());
    return false;
  }
  std::printf("| %s | %d | %d | %lld | %.3f |", name.c_str(), static_cast<int>(variables.size()), c->num_parameters,
              c->factor_nonzeros, rise_s);
  if (!ceres) {
    std::printf(" | | |\n");
    return true;
  }
  const Timer t_ceres;
  Result<std::vector<Eigen::MatrixXd>> r = CovarianceWithCeres(*problem, variables, false, threads);
  const double ceres_s = t_ceres.ElapsedSeconds();
  if (!r.ok()) {
    std::printf(" failed: %s | | |\n", r.status().message().c_str());
    return true;
  }
  double worst = 0.0;
  for (size_t i = 0; i < variables.size(); ++i) {
    worst = std::max(worst, (c->blocks[i] - (*r)[i]).norm() / (*r)[i].norm());
  }
  std::printf(" %.3f | %.1fx | %.1e |\n", ceres_s, ceres_s / rise_s, worst);
  std::fflush(stdout);
  return true;
}

int Main(int argc, char** argv) {
  CLI::App app{"Marginal covariances of every free variable, rise beside ceres::Covariance (SPARSE_QR), after a "
               "batch dog-leg solve: BAL with pseudo-Huber (b = 1) and two cameras held, pose graphs with pose 0 held"};
  std::vector<std::string> bal_files, graph_files;
  int threads = 2;
  bool no_ceres = false;
  app.add_option("--bal", bal_files, "BAL files");
  app.add_option("--posegraph", graph_files, "pose-graph files (EDGE3 / g2o)");
  app.add_option("--threads", threads, "threads")->check(CLI::Range(1, 64));
  app.add_flag("--no-ceres", no_ceres, "rise only (Ceres's dense QR is slow on large problems)");
  CLI11_PARSE(app, argc, argv);
  mallopt(M_TRIM_THRESHOLD, 1 << 30);
  mallopt(M_MMAP_THRESHOLD, 1 << 30);
  std::printf("| problem | blocks | parameters | factor nonzeros | rise s | Ceres s | Ceres / rise | worst relative "
              "difference |\n|---|---:|---:|---:|---:|---:|---:|---:|\n");
  int failures = 0;
  for (const std::string& f : bal_files) {
    Result<BalProblem> bal = ReadBal(f);
    if (!bal.ok()) {
      std::fprintf(stderr, "%s\n", bal.status().message().c_str());
      return 1;
    }
    Problem problem;
    const BalProblemIds ids = AddBalToProblem(*bal, Kernel(true), &problem);
    problem.SetConstant(ids.cameras[0], true);
    problem.SetConstant(ids.cameras[1], true);
    failures += !Compare(f, &problem, threads, !no_ceres);
  }
  for (const std::string& f : graph_files) {
    Result<PoseGraph> graph = ReadPoseGraph(f);
    if (!graph.ok()) {
      std::fprintf(stderr, "%s\n", graph.status().message().c_str());
      return 1;
    }
    Problem problem;
    const PoseGraphIds ids = AddPoseGraphToProblem(*graph, Kernel(false), &problem);
    for (const std::vector<int>& part : PoseGraphComponents(*graph)) problem.SetConstant(ids.poses[part[0]], true);
    failures += !Compare(f, &problem, threads, !no_ceres);
  }
  return failures == 0 ? 0 : 1;
}

}  // namespace
}  // namespace rise

int main(int argc, char** argv) { return rise::Main(argc, argv); }
