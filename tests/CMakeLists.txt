# SPDX-License-Identifier: BSD-3-Clause

add_library(rise_testing STATIC testing/datasets.cc testing/numeric_jacobian.cc)
target_include_directories(rise_testing PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(rise_testing PUBLIC rise::rise GTest::gtest)
target_compile_definitions(rise_testing PRIVATE RISE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
# The rendered-sequence fixture needs OpenCV: its own library, so only the
# sfm tests that render link it.
add_library(rise_testing_sfm STATIC testing/rendered_sequence.cc)
target_link_libraries(rise_testing_sfm PUBLIC rise_testing rise::sfm opencv_core)
target_compile_options(rise_testing_sfm PRIVATE ${RISE_WARNINGS})

add_subdirectory(core)
add_subdirectory(model)
add_subdirectory(linear)
add_subdirectory(solve)
add_subdirectory(io)
add_subdirectory(online)
add_subdirectory(sfm)
add_subdirectory(apps)
add_subdirectory(fuzz)
