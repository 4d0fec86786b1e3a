#!/bin/sh
# SPDX-License-Identifier: BSD-3-Clause
# Installs a built rise tree into a scratch prefix, then configures, builds and
# runs a consumer project that does find_package(rise) against that prefix.
#
#   check_install.sh BUILD_DIR SCRATCH_DIR CONSUMER_SRC [BUILD_TYPE] [SANITIZE] [CMAKE] [CXX]
#
# BUILD_DIR     the configured and built top-level rise build tree (not rebuilt here).
# SCRATCH_DIR   wiped and recreated: SCRATCH_DIR/prefix, SCRATCH_DIR/consumer-build.
# CONSUMER_SRC  tests/install/consumer.
# BUILD_TYPE    CMAKE_BUILD_TYPE for the consumer (default Release).
# SANITIZE      ON if the parent was built with RISE_SANITIZE (the consumer then
#               links the ASan/UBSan runtime too); default OFF.
# CMAKE, CXX    the cmake and C++ compiler the parent used (defaults: cmake, $CXX).
set -u

fail() {
  echo "check_install: FAILED: $*" >&2
  exit 1
}

[ $# -ge 3 ] || fail "usage: check_install.sh BUILD_DIR SCRATCH_DIR CONSUMER_SRC [BUILD_TYPE] [SANITIZE] [CMAKE] [CXX]"
build=$1
scratch=$2
consumer=$3
build_type=${4:-Release}
sanitize=${5:-OFF}
cmake=${6:-cmake}
cxx=${7:-}

[ -f "$build/cmake_install.cmake" ] || fail "$build is not a configured CMake build tree (no cmake_install.cmake)"
[ -f "$consumer/CMakeLists.txt" ] || fail "$consumer has no CMakeLists.txt"
case $scratch in
  "" | / ) fail "refusing scratch dir '$scratch'" ;;
esac

prefix=$scratch/prefix
consumer_build=$scratch/consumer-build
rm -rf "$scratch" || fail "cannot remove $scratch"
mkdir -p "$scratch" || fail "cannot create $scratch"

# 1. Install (no build: cmake --install only copies what is already built).
echo "check_install: $cmake --install $build --prefix $prefix --config $build_type"
if ! "$cmake" --install "$build" --prefix "$prefix" --config "$build_type"; then
  fail "cmake --install $build failed. If it reports a missing file, build the libraries and the CLI first" \
       "(cmake --build $build --target rise_cli test_apps_cli_test); otherwise the install rules are wrong."
fi

# Everything installed must be under the prefix (no absolute DESTINATIONs).
if [ -f "$build/install_manifest.txt" ]; then
  outside=$(grep -v "^$prefix/" "$build/install_manifest.txt" || true)
  [ -z "$outside" ] || fail "files installed outside the prefix $prefix: $outside"
fi

# 2. The installed binary.
[ -x "$prefix/bin/rise" ] || fail "$prefix/bin/rise is missing or not executable"
if ! "$prefix/bin/rise" --help >"$scratch/rise-help.txt" 2>&1; then
  cat "$scratch/rise-help.txt" >&2
  fail "$prefix/bin/rise --help exited non-zero"
fi
grep -q "generate-bal" "$scratch/rise-help.txt" || fail "$prefix/bin/rise --help does not list generate-bal"
# rise sfm comes from the module rise-sfm.so, found relative to the installed binary.
grep -q "^  sfm .*structure from motion" "$scratch/rise-help.txt" ||
  fail "$prefix/bin/rise --help does not list a working sfm (is rise-sfm.so installed?): $(grep '^  sfm' "$scratch/rise-help.txt")"
"$prefix/bin/rise" --version | grep -q "OpenCV [0-9]" || fail "$prefix/bin/rise --version names no OpenCV: the sfm module did not load"

# 3. The installed package.
config=$(find "$prefix" -name riseConfig.cmake -print | head -n 1)
[ -n "$config" ] || fail "no riseConfig.cmake under $prefix"
targets=$(dirname "$config")/riseTargets.cmake
[ -f "$targets" ] || fail "no riseTargets.cmake beside $config"
[ -f "$prefix/include/rise/io/bal.h" ] || fail "public headers not installed: no $prefix/include/rise/io/bal.h"
if ! grep -q "INTERFACE_INCLUDE_DIRECTORIES" "$targets"; then
  echo "check_install: WARNING: $targets sets no INTERFACE_INCLUDE_DIRECTORIES: consumers will not find" \
       "the rise headers. (CMAKE_INSTALL_INCLUDEDIR was empty when rise_add_library ran: include(GNUInstallDirs)" \
       "must come before add_subdirectory(src) in the top-level CMakeLists.txt.)" >&2
fi

# 4. Configure, build and run the consumer against the prefix only.
set -- -S "$consumer" -B "$consumer_build" -DCMAKE_PREFIX_PATH="$prefix" -DCMAKE_BUILD_TYPE="$build_type"
[ -n "$cxx" ] && set -- "$@" -DCMAKE_CXX_COMPILER="$cxx"
case $sanitize in
  ON | on | 1 | TRUE | true | YES | yes)
    set -- "$@" "-DCMAKE_CXX_FLAGS=-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined" \
                "-DCMAKE_EXE_LINKER_FLAGS=-fsanitize=address,undefined" ;;
esac
echo "check_install: $cmake $*"
"$cmake" "$@" || fail "configuring the consumer against $prefix failed (find_package(rise) or its dependencies)"
"$cmake" --build "$consumer_build" --config "$build_type" || fail "building the consumer against $prefix failed"

exe=$consumer_build/rise_install_consumer
[ -x "$exe" ] || exe=$consumer_build/$build_type/rise_install_consumer
[ -x "$exe" ] || fail "consumer executable not found in $consumer_build"
"$exe" || fail "the consumer ran but its solve was not usable (exit $?)"

echo "check_install: OK ($prefix)"
