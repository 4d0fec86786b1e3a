# SPDX-License-Identifier: BSD-3-Clause
cmake_minimum_required(VERSION 3.18)
project(rise VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
list(APPEND CMAKE_MODULE_PATH "${CMAKE_CURRENT_SOURCE_DIR}/cmake")

option(RISE_BUILD_TESTS "Build the GoogleTest suite" ON)
option(RISE_BUILD_BENCHMARKS "Build the Google Benchmark micro-benchmarks" ON)
option(RISE_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
# A sanitized extension module loads only into a python with libasan
# preloaded, so scripts/test.sh turns this off for its sanitizer pass.
option(RISE_BUILD_PYTHON "Build the Python bindings (pybind11) and their pytest suite" ON)
option(RISE_BUILD_FUZZERS "Build libFuzzer binaries of the readers (clang only; docs/fuzzing.md)" OFF)
# The rise command and the benchmarks allocate through jemalloc with huge
# pages when Debian's libjemalloc-dev is installed (docs/benchmarks.md: on
# this project's VM, page faults took a third of an online BA feed). The
# libraries leave the allocator to whoever links them.
option(RISE_USE_JEMALLOC "Link the rise command and the benchmarks with jemalloc when it is installed" ON)
if(RISE_BUILD_FUZZERS AND NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "RISE_BUILD_FUZZERS needs clang (libFuzzer): configure with CMAKE_CXX_COMPILER=clang++")
endif()
if(RISE_BUILD_FUZZERS AND NOT RISE_BUILD_TESTS)
  message(FATAL_ERROR "RISE_BUILD_FUZZERS lives in tests/fuzz: keep RISE_BUILD_TESTS on")
endif()

if(RISE_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()
if(RISE_BUILD_FUZZERS)
  # Coverage feedback from all of rise, not only the harness; libFuzzer's main
  # is linked into the fuzzer binaries alone (tests/fuzz).
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()

find_package(Threads REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(Ceres 2.0 REQUIRED)
include(FindRiseSuiteSparse)          # SuiteSparse::CHOLMOD, SPQR, COLAMD, ...
find_package(BZip2 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs features2d calib3d videoio)
find_package(PkgConfig REQUIRED)
include(FindRiseVLFeat)               # VLFeat::VLFeat (SIFT as COLMAP extracts it)
pkg_check_modules(LIBEXIF REQUIRED IMPORTED_TARGET libexif)  # EXIF focal lengths (rise sfm's first guess).

# Before any target: rise_add_library's INSTALL_INTERFACE and install() read these.
include(GNUInstallDirs)
include(RiseHelpers)

# Not under the sanitizers (they bring their own allocator) nor into the
# Python module (an allocator must be the process's from its start).
set(RISE_JEMALLOC_LIBRARY "")
if(RISE_USE_JEMALLOC AND NOT RISE_SANITIZE AND NOT RISE_BUILD_FUZZERS)
  find_library(RISE_JEMALLOC jemalloc)
  if(RISE_JEMALLOC)
    set(RISE_JEMALLOC_LIBRARY ${RISE_JEMALLOC})
    message(STATUS "rise: the rise command and benchmarks allocate through ${RISE_JEMALLOC}")
  else()
    message(STATUS "rise: jemalloc not found (Debian: libjemalloc-dev); the tools use the C library's malloc")
  endif()
endif()

add_subdirectory(src)
add_subdirectory(apps)

if(RISE_BUILD_TESTS)
  enable_testing()
  # Real data lives beside the repository (../shared/datasets); RISE_DATASETS overrides.
  if(DEFINED ENV{RISE_DATASETS})
    set(RISE_DATASETS_DIR "$ENV{RISE_DATASETS}")
  else()
    get_filename_component(RISE_DATASETS_DIR "${PROJECT_SOURCE_DIR}/../shared/datasets" ABSOLUTE)
  endif()
  find_package(GTest REQUIRED)
  add_subdirectory(tests)
endif()
if(RISE_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
  add_subdirectory(bench)
endif()
if(RISE_BUILD_PYTHON)
  # Debian's pybind11, numpy and pytest are the system interpreter's; a
  # python3 earlier on PATH (pyenv, a venv) may lack them.
  if(NOT PYTHON_EXECUTABLE AND EXISTS /usr/bin/python3)
    set(PYTHON_EXECUTABLE /usr/bin/python3 CACHE FILEPATH "Python the bindings are built for")
  endif()
  add_subdirectory(python)
endif()

# Installation: library, public headers, the rise binary, and an exported package.
include(CMakePackageConfigHelpers)
install(DIRECTORY include/rise DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(EXPORT riseTargets NAMESPACE rise:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/rise)
configure_package_config_file(cmake/riseConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/riseConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/rise)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/riseConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/riseConfig.cmake
              ${CMAKE_CURRENT_BINARY_DIR}/riseConfigVersion.cmake
              cmake/FindRiseSuiteSparse.cmake
              cmake/FindRiseVLFeat.cmake
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/rise)
