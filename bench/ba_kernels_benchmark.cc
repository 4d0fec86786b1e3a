// SPDX-License-Identifier: BSD-3-Clause
// Hot kernels: projection with Jacobians, the objective of a BA scene and of
// a pose graph (what every proposal evaluates), Jacobian evaluation, and one
// Schur-complement solve (dense and CHOLMOD reduced systems), on synthetic
// problems so the benchmark needs no external data.
#include <benchmark/benchmark.h>

#include "rise/core/camera.h"
#include "rise/io/bal.h"
#include "rise/io/pose_graph.h"
#include "rise/io/sphere_generator.h"
#include "rise/io/synthetic_bal.h"
#include "rise/linear/block_jacobian.h"
#include "rise/linear/linear_solver.h"

namespace rise {
namespace {

void BM_ProjectBalWithJacobians(benchmark::State& state) {
  const double camera[9] = {0.1, -0.2, 0.05, 0.3, -0.1, -4.0, 500.0, -0.05, 0.01};
  const double point[3] = {0.2, 0.1, 0.3};
  double u[2], dcam[18], dpoint[6];
  for (auto _ : state) {
    ProjectBal(camera, point, u, dcam, dpoint);
    benchmark::DoNotOptimize(dcam);
    benchmark::DoNotOptimize(dpoint);
  }
}
BENCHMARK(BM_ProjectBalWithJacobians);

struct Scene {
  Problem problem;
  ParameterLayout layout;
  explicit Scene(int cameras, int points) {
    SyntheticBalOptions o;
    o.num_cameras = cameras;
    o.num_points = points;
    AddBalToProblem(MakeSyntheticBal(o).problem, RobustKernel{LossType::kPseudoHuber, 1.0}, &problem);
    layout = MakeParameterLayout(problem, true);
  }
};

// Observations in point order, as in the BAL files: consecutive factors see
// different cameras.
void BM_ObjectiveBal(benchmark::State& state) {
  Scene scene(static_cast<int>(state.range(0)), 4000);
  for (auto _ : state) benchmark::DoNotOptimize(scene.problem.Objective(1));
  state.SetItemsProcessed(state.iterations() * scene.problem.num_factors());
}
BENCHMARK(BM_ObjectiveBal)->Arg(20);

// The paper's sphere (2500 poses, 4949 SE(3) between factors).
void BM_ObjectivePoseGraph(benchmark::State& state) {
  Problem problem;
  AddPoseGraphToProblem(GenerateSphereInstance(SphereOptions()).graph, RobustKernel(), &problem);
  for (auto _ : state) benchmark::DoNotOptimize(problem.Objective(1));
  state.SetItemsProcessed(state.iterations() * problem.num_factors());
}
BENCHMARK(BM_ObjectivePoseGraph);

void BM_EvaluateJacobian(benchmark::State& state) {
  Scene scene(static_cast<int>(state.range(0)), 2000);
  BlockJacobian J(scene.problem, scene.layout);
  for (auto _ : state) {
    benchmark::DoNotOptimize(J.Evaluate(scene.problem, 1, Robustification::kIrls).ok());
  }
  state.SetItemsProcessed(state.iterations() * scene.problem.num_factors());
}
BENCHMARK(BM_EvaluateJacobian)->Arg(20);

void BM_SchurSolve(benchmark::State& state) {
  Scene scene(static_cast<int>(state.range(0)), 2000);
  BlockJacobian J(scene.problem, scene.layout);
  (void)J.Evaluate(scene.problem, 1, Robustification::kIrls);
  Eigen::VectorXd D;
  J.ColumnSquaredNorms(&D, 1);
  D *= 1e-8;
  LinearSolverOptions options;
  options.dense_threshold = static_cast<int>(state.range(1));
  auto solver = MakeLinearSolver(scene.problem, scene.layout, options);
  Eigen::VectorXd x;
  for (auto _ : state) {
    benchmark::DoNotOptimize(solver->Solve(J, D, &x).ok());
  }
}
// Reduced systems of 20 and 60 cameras, dense (threshold 10000) and CHOLMOD (0).
BENCHMARK(BM_SchurSolve)->Args({20, 10000})->Args({20, 0})->Args({60, 10000})->Args({60, 0});

}  // namespace
}  // namespace rise
