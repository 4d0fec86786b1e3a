#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# Installs rise's build and test dependencies from Debian 12 packages (run as root).
set -euo pipefail
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends \
  build-essential cmake pkg-config \
  libeigen3-dev libsuitesparse-dev libceres-dev libgoogle-glog-dev libgflags-dev \
  libopencv-dev libvlfeat-dev libexif-dev libbz2-dev libcli11-dev nlohmann-json3-dev libjemalloc-dev \
  libgtest-dev libgmock-dev googletest libbenchmark-dev \
  bzip2 python3 python3-matplotlib \
  python3-dev python3-numpy python3-pytest pybind11-dev >/dev/null
