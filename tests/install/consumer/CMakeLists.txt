# SPDX-License-Identifier: BSD-3-Clause
# A downstream project that uses an installed rise (tests/install/check_install.sh).
cmake_minimum_required(VERSION 3.18)
project(rise_install_consumer LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)

find_package(rise REQUIRED)

add_executable(rise_install_consumer main.cc)
target_link_libraries(rise_install_consumer PRIVATE rise::rise)
target_compile_options(rise_install_consumer PRIVATE -Wall -Wextra -Wpedantic)
