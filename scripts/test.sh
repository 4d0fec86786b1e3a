#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# Command two: build and run the whole test suite twice, as a Release build and
# as an AddressSanitizer + UndefinedBehaviorSanitizer build. Real datasets are
# read from ../shared/datasets (override with RISE_DATASETS).
set -euo pipefail
cd "$(dirname "$0")/.."
# Installs only what is missing (a no-op on a machine that ran command one).
need=0
for p in cmake g++ pkg-config libeigen3-dev libsuitesparse-dev libceres-dev libopencv-dev libvlfeat-dev libexif-dev libbz2-dev libcli11-dev \
         nlohmann-json3-dev libgtest-dev libgmock-dev libbenchmark-dev python3-dev python3-numpy python3-pytest python3-matplotlib \
         pybind11-dev; do
  dpkg -s "$p" >/dev/null 2>&1 || need=1
done
if [ "$need" = 1 ]; then bash scripts/install-deps.sh; fi
jobs=$(nproc)
export CTEST_OUTPUT_ON_FAILURE=1
for config in release asan; do
  if [ "$config" = release ]; then
    flags=(-DCMAKE_BUILD_TYPE=Release)
  else
    # halt_on_error keeps a sanitizer report fatal; leak checks cover rise's own allocations.
    # -O1 -g1 (line tables) as ASan recommends: UBSan's checks made the -O2 -g
    # build take 20 of CI's minutes; at -O1 -g1 it takes 11, and the tests
    # run no slower. The Python bindings are left out: a sanitized extension
    # loads only into a python with libasan preloaded (the Release pass runs
    # their pytest suite).
    flags=(-DCMAKE_BUILD_TYPE=RelWithDebInfo "-DCMAKE_CXX_FLAGS_RELWITHDEBINFO=-O1 -g1 -DNDEBUG"
           -DRISE_SANITIZE=ON -DRISE_BUILD_BENCHMARKS=OFF -DRISE_BUILD_PYTHON=OFF)
    export ASAN_OPTIONS=halt_on_error=1:detect_leaks=1
    export UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1
  fi
  echo "=== rise: $config build ==="
  cmake -S . -B "build/test-$config" "${flags[@]}"
  cmake --build "build/test-$config" -j"$jobs"
  echo "=== rise: $config tests ==="
  if [ "$config" = release ]; then
    ctest --test-dir "build/test-$config" -j"$jobs" --output-on-failure
  else
    # Tests labelled "heavy" (the real-BAL regression, the sphere2500 feed) take
    # minutes under the sanitizers; the same code runs there on small problems.
    ctest --test-dir "build/test-$config" -j"$jobs" --output-on-failure -LE heavy
  fi
done
