# SPDX-License-Identifier: BSD-3-Clause
add_executable(rise_cli rise.cc bal.cc bench.cc report.cc)
set_target_properties(rise_cli PROPERTIES OUTPUT_NAME rise)
target_link_libraries(rise_cli PRIVATE rise::rise CLI11::CLI11 nlohmann_json::nlohmann_json)
target_compile_options(rise_cli PRIVATE ${RISE_WARNINGS})
install(TARGETS rise_cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
