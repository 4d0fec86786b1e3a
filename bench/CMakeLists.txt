# SPDX-License-Identifier: BSD-3-Clause
# Micro-benchmarks of the hot kernels (Google Benchmark). Whole-solver
# comparisons run in one process via `rise bench bal` (docs/benchmarks.md).
add_executable(rise_kernels_benchmark ba_kernels_benchmark.cc)
target_link_libraries(rise_kernels_benchmark PRIVATE rise::rise benchmark::benchmark benchmark::benchmark_main)
target_compile_options(rise_kernels_benchmark PRIVATE ${RISE_WARNINGS})
rise_use_allocator(rise_kernels_benchmark)

# RISE vs iSAM online on one feed (scenario benchmark, not Google Benchmark).
add_executable(rise_incremental_benchmark incremental_benchmark.cc)
target_link_libraries(rise_incremental_benchmark PRIVATE rise::rise CLI11::CLI11)
target_compile_options(rise_incremental_benchmark PRIVATE ${RISE_WARNINGS})
rise_use_allocator(rise_incremental_benchmark)

# Marginal covariances, rise vs ceres::Covariance on the same problem.
add_executable(rise_covariance_benchmark covariance_benchmark.cc)
target_link_libraries(rise_covariance_benchmark PRIVATE rise::rise CLI11::CLI11)
target_compile_options(rise_covariance_benchmark PRIVATE ${RISE_WARNINGS})
rise_use_allocator(rise_covariance_benchmark)
