# SPDX-License-Identifier: BSD-3-Clause
# End-to-end tests of the `rise` binary: cli_test runs it as a child process.
rise_add_test(NAME apps/cli_test SRCS cli_test.cc DEPS rise::rise nlohmann_json::nlohmann_json)
target_compile_definitions(test_apps_cli_test PRIVATE RISE_CLI_PATH="$<TARGET_FILE:rise_cli>")
add_dependencies(test_apps_cli_test rise_cli)
set_tests_properties(apps/cli_test PROPERTIES TIMEOUT 300 LABELS "apps")

# Installs this build tree into a scratch prefix and builds a consumer project
# against it (find_package(rise), rise::rise). It only installs what is already
# built (libraries and rise_cli: build them first, e.g. with test_apps_cli_test);
# it never rebuilds this tree.
if(RISE_SANITIZE)
  set(_rise_consumer_sanitize ON)
else()
  set(_rise_consumer_sanitize OFF)
endif()
if(CMAKE_BUILD_TYPE)
  set(_rise_consumer_build_type "${CMAKE_BUILD_TYPE}")
else()
  set(_rise_consumer_build_type Release)
endif()
add_test(NAME apps/install_consumer
  COMMAND sh "${PROJECT_SOURCE_DIR}/tests/install/check_install.sh"
          "${CMAKE_BINARY_DIR}"
          "${CMAKE_BINARY_DIR}/install_consumer_scratch"
          "${PROJECT_SOURCE_DIR}/tests/install/consumer"
          "${_rise_consumer_build_type}"
          "${_rise_consumer_sanitize}"
          "${CMAKE_COMMAND}"
          "${CMAKE_CXX_COMPILER}")
set_tests_properties(apps/install_consumer PROPERTIES
  TIMEOUT 600
  LABELS "apps;install")
