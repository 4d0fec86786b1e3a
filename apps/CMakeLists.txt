# SPDX-License-Identifier: BSD-3-Clause
# What the rise command and its sfm module (rise-sfm.so) share: reports,
# plots' external scripts, covariance output.
add_library(rise_cli_common STATIC report.cc covariance_report.cc external_tool.cc)
target_link_libraries(rise_cli_common PUBLIC rise::core rise::model rise::linear rise::solve rise::io rise::online
                                             CLI11::CLI11 nlohmann_json::nlohmann_json)
target_compile_options(rise_cli_common PRIVATE ${RISE_WARNINGS})
# --plot finds scripts/plot_*.py here when run from the build tree; --version prints PROJECT_VERSION.
target_compile_definitions(rise_cli_common PUBLIC RISE_SOURCE_DIR="${PROJECT_SOURCE_DIR}" RISE_VERSION="${PROJECT_VERSION}")

# rise bal, bench, generate-bal, spheres and posegraph (pose graphs, the
# paper's Sec. VI experiment). No OpenCV: rise sfm is in the module below.
add_executable(rise_cli rise.cc bal.cc bench.cc spheres.cc posegraph.cc)
set_target_properties(rise_cli PROPERTIES OUTPUT_NAME rise)
target_link_libraries(rise_cli PRIVATE rise_cli_common ${CMAKE_DL_LIBS})
target_compile_options(rise_cli PRIVATE ${RISE_WARNINGS})
rise_use_allocator(rise_cli)
file(RELATIVE_PATH rise_sfm_module_dir "${CMAKE_INSTALL_FULL_BINDIR}" "${CMAKE_INSTALL_FULL_LIBDIR}/rise")
target_compile_definitions(rise_cli PRIVATE RISE_SFM_MODULE_RELATIVE_DIR="${rise_sfm_module_dir}")
install(TARGETS rise_cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(PROGRAMS ${PROJECT_SOURCE_DIR}/scripts/plot_spheres.py ${PROJECT_SOURCE_DIR}/scripts/plot_run.py
        ${PROJECT_SOURCE_DIR}/scripts/plot_sfm.py
        DESTINATION ${CMAKE_INSTALL_DATADIR}/rise)

# rise sfm and rise bench sfm (images or a video in, cameras and points out),
# loaded by rise only for them: OpenCV's readers bring some 240 shared
# libraries, which cost every other command 0.18 s to load (sfm_module.h).
add_library(rise_sfm_module MODULE sfm_module.cc sfm.cc bench_sfm.cc)
set_target_properties(rise_sfm_module PROPERTIES OUTPUT_NAME rise-sfm PREFIX "" SUFFIX ".so")
target_link_libraries(rise_sfm_module PRIVATE rise_cli_common rise::sfm opencv_core)
target_compile_options(rise_sfm_module PRIVATE ${RISE_WARNINGS})
if(NOT RISE_SANITIZE)
  # Every symbol resolved at link time (a sanitized module takes the
  # sanitizer runtime from the executable that loads it).
  target_link_options(rise_sfm_module PRIVATE -Wl,--no-undefined)
endif()
add_dependencies(rise_cli rise_sfm_module)
install(TARGETS rise_sfm_module LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}/rise)
