# SPDX-License-Identifier: BSD-3-Clause

# Each module's tests link only that module and what it depends on (plus
# what a test itself includes): rise_testing needs core alone, the numeric
# Jacobian checks model, the rendered sequences sfm.
add_library(rise_testing STATIC testing/datasets.cc)
target_include_directories(rise_testing PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(rise_testing PUBLIC rise::core GTest::gtest)
target_compile_definitions(rise_testing PRIVATE RISE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_library(rise_testing_model STATIC testing/numeric_jacobian.cc)
target_link_libraries(rise_testing_model PUBLIC rise_testing rise::model)
target_compile_options(rise_testing_model PRIVATE ${RISE_WARNINGS})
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
