# SPDX-License-Identifier: BSD-3-Clause
add_executable(rise_cli rise.cc bal.cc bench.cc report.cc covariance_report.cc)
set_target_properties(rise_cli PROPERTIES OUTPUT_NAME rise)
target_link_libraries(rise_cli PRIVATE rise::rise CLI11::CLI11 nlohmann_json::nlohmann_json)
target_compile_options(rise_cli PRIVATE ${RISE_WARNINGS})
install(TARGETS rise_cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
# rise spheres and rise posegraph (pose graphs, the paper's Sec. VI experiment).
target_sources(rise_cli PRIVATE spheres.cc posegraph.cc external_tool.cc)
# --plot finds scripts/plot_*.py here when run from the build tree; --version prints PROJECT_VERSION.
target_compile_definitions(rise_cli PRIVATE RISE_SOURCE_DIR="${PROJECT_SOURCE_DIR}" RISE_VERSION="${PROJECT_VERSION}")
install(PROGRAMS ${PROJECT_SOURCE_DIR}/scripts/plot_spheres.py ${PROJECT_SOURCE_DIR}/scripts/plot_run.py
        ${PROJECT_SOURCE_DIR}/scripts/plot_sfm.py
        DESTINATION ${CMAKE_INSTALL_DATADIR}/rise)
# rise sfm (images or a video in, cameras and points out).
target_sources(rise_cli PRIVATE sfm.cc bench_sfm.cc)
# Only rise.cc uses OpenCV itself (its version for --version, and silencing
# its logging); rise sfm reaches it through rise::sfm.
target_link_libraries(rise_cli PRIVATE opencv_core)
