#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# Command one: install the Debian packages, build rise (Release), and refine the
# bundled default BAL problem with Dog-Leg, writing results to build/quickstart/.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
cmake -S . -B build/release -DCMAKE_BUILD_TYPE=Release -DRISE_BUILD_TESTS=OFF -DRISE_BUILD_BENCHMARKS=OFF
cmake --build build/release -j"$(nproc)" --target rise_cli _rise
mkdir -p build/quickstart
build/release/apps/rise bal datasets/synthetic-ring-12-400.bal \
  --solver dogleg --loss pseudo-huber --loss-scale 1 \
  --output build/quickstart/refined.bal --ply build/quickstart/refined.ply \
  --report build/quickstart/report.json
echo "wrote build/quickstart/refined.bal, refined.ply, report.json"
