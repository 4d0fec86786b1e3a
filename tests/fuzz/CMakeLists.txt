# SPDX-License-Identifier: BSD-3-Clause
# The fuzz targets of every reader (docs/fuzzing.md). Always built: a replay
# tool that runs the saved corpora and crashers through the targets, as ctest
# tests (under the sanitizers in the test script's second pass). With
# RISE_BUILD_FUZZERS (clang only), also one libFuzzer binary per target.
add_library(rise_fuzz_targets STATIC fuzz_targets.cc)
target_link_libraries(rise_fuzz_targets PUBLIC rise::io rise::sfm)
target_compile_options(rise_fuzz_targets PRIVATE ${RISE_WARNINGS})

add_executable(rise_fuzz_replay replay_main.cc)
target_link_libraries(rise_fuzz_replay PRIVATE rise_fuzz_targets)
target_compile_options(rise_fuzz_replay PRIVATE ${RISE_WARNINGS})

set(_rise_fuzz_targets bal:FuzzBal pose_graph:FuzzPoseGraph colmap_text:FuzzColmapText calibration:FuzzCalibration)
foreach(entry ${_rise_fuzz_targets})
  string(REPLACE ":" ";" pair ${entry})
  list(GET pair 0 name)
  list(GET pair 1 function)
  set(inputs ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name})
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/crashers/${name})
    list(APPEND inputs ${CMAKE_CURRENT_SOURCE_DIR}/crashers/${name})
  endif()
  # The smallest real BAL files seed the bal target from the datasets (never
  # copied into the repository); absent datasets just leave them out.
  if(name STREQUAL "bal" AND EXISTS ${RISE_DATASETS_DIR}/bal/gtsam)
    list(APPEND inputs ${RISE_DATASETS_DIR}/bal/gtsam/dubrovnik-1-1-pre.txt
                       ${RISE_DATASETS_DIR}/bal/gtsam/dubrovnik-3-7-18-pre.txt)
  endif()
  add_test(NAME fuzz/${name}_replay COMMAND rise_fuzz_replay ${name} ${inputs})
  set_tests_properties(fuzz/${name}_replay PROPERTIES TIMEOUT 600)
  if(RISE_BUILD_FUZZERS)
    add_executable(rise_fuzz_${name} fuzzer_main.cc)
    target_compile_definitions(rise_fuzz_${name} PRIVATE RISE_FUZZ_TARGET=${function})
    target_compile_options(rise_fuzz_${name} PRIVATE -fsanitize=fuzzer)
    target_link_options(rise_fuzz_${name} PRIVATE -fsanitize=fuzzer)
    target_link_libraries(rise_fuzz_${name} PRIVATE rise_fuzz_targets)
  endif()
endforeach()
