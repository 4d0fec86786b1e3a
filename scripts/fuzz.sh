#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# Fuzzes rise's readers with libFuzzer under ASan + UBSan (clang only; see
# docs/fuzzing.md):  scripts/fuzz.sh [SECONDS [TARGET...]]
# Each target runs SECONDS (default 600) from its committed corpus, then the
# inputs that reached new coverage are merged back into tests/fuzz/corpus/.
# A crash stops the script and leaves the input in build/fuzz/crash-TARGET-*.
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-600}
shift || true
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then targets=(bal pose_graph colmap_text calibration); fi
if ! command -v clang++ >/dev/null; then
  echo "fuzz.sh: clang++ is not installed (apt-get install clang)" >&2
  exit 1
fi
cmake -S . -B build/fuzz -DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++ -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  "-DCMAKE_CXX_FLAGS_RELWITHDEBINFO=-O1 -g1" -DRISE_SANITIZE=ON -DRISE_BUILD_FUZZERS=ON -DRISE_BUILD_BENCHMARKS=OFF >/dev/null
cmake --build build/fuzz -j"$(nproc)" --target "${targets[@]/#/rise_fuzz_}"
export ASAN_OPTIONS=halt_on_error=1:detect_leaks=1
export UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1
for t in "${targets[@]}"; do
  work="build/fuzz/work-$t"
  mkdir -p "$work"
  extra=(-timeout=10)
  seeds=()
  # Real BAL seeds are read from the datasets, not copied into the corpus.
  datasets=${RISE_DATASETS:-../shared/datasets}
  if [ "$t" = bal ] && [ -d "$datasets/bal/gtsam" ]; then seeds=("$datasets/bal/gtsam"); fi
  if [ "$t" = calibration ]; then
    # OpenCV parses in a child process that rise stops after 10 s (it hangs on
    # some files), so a unit may take that long. A matrix header asking for
    # 100 GB fails in malloc without the sanitizer and OpenCV throws (handled);
    # under ASan and libFuzzer's malloc limit, which the child inherits, the
    # same request would end the run, and ASan's poisoning of a multi-GB block
    # takes seconds.
    extra=(-timeout=30 -malloc_limit_mb=1048576)
    export ASAN_OPTIONS=halt_on_error=1:detect_leaks=1:allocator_may_return_null=1:max_allocation_size_mb=2048
  fi
  echo "=== fuzzing $t for $seconds s ==="
  "build/fuzz/tests/fuzz/rise_fuzz_$t" -max_total_time="$seconds" -max_len=4096 -rss_limit_mb=4096 "${extra[@]}" \
    -dict="tests/fuzz/dict/$t.dict" -artifact_prefix="build/fuzz/crash-$t-" -print_final_stats=1 \
    "$work" "tests/fuzz/corpus/$t" "${seeds[@]}"
  "build/fuzz/tests/fuzz/rise_fuzz_$t" -merge=1 "tests/fuzz/corpus/$t" "$work"
done
