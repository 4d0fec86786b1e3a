# SPDX-License-Identifier: BSD-3-Clause
# Warnings are PRIVATE to each rise target; third-party headers are SYSTEM.
set(RISE_WARNINGS -Wall -Wextra -Wpedantic -Wshadow=local -Wnon-virtual-dtor -Wno-sign-compare)

# rise_add_library(NAME SRCS ... DEPS ... [PRIVATE_DEPS ...])
function(rise_add_library name)
  cmake_parse_arguments(ARG "" "" "SRCS;DEPS;PRIVATE_DEPS" ${ARGN})
  add_library(rise_${name} ${ARG_SRCS})
  add_library(rise::${name} ALIAS rise_${name})
  # src/ is each module's own: a private header is never reached from another
  # module (tests that inspect internals ask for it with INTERNAL).
  target_include_directories(rise_${name} PUBLIC
    $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include>
    $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
  target_include_directories(rise_${name} PRIVATE ${PROJECT_SOURCE_DIR}/src)
  target_link_libraries(rise_${name} PUBLIC ${ARG_DEPS} PRIVATE ${ARG_PRIVATE_DEPS})
  target_compile_options(rise_${name} PRIVATE ${RISE_WARNINGS})
  set_target_properties(rise_${name} PROPERTIES EXPORT_NAME ${name})
  install(TARGETS rise_${name} EXPORT riseTargets
    ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
    LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
    RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
endfunction()

# rise_add_test(NAME module/name SRCS ... DEPS ... [INTERNAL]): registers ctest
# "module/name". INTERNAL: the test reads its module's private headers (src/).
function(rise_add_test)
  cmake_parse_arguments(ARG "INTERNAL" "NAME" "SRCS;DEPS" ${ARGN})
  string(REPLACE "/" "_" target "test_${ARG_NAME}")
  add_executable(${target} ${ARG_SRCS})
  if(ARG_INTERNAL)
    target_include_directories(${target} PRIVATE ${PROJECT_SOURCE_DIR}/src)
  endif()
  target_link_libraries(${target} PRIVATE ${ARG_DEPS} rise_testing GTest::gtest GTest::gtest_main)
  target_compile_options(${target} PRIVATE ${RISE_WARNINGS})
  add_test(NAME ${ARG_NAME} COMMAND ${target})
  set_tests_properties(${ARG_NAME} PROPERTIES
    ENVIRONMENT "RISE_DATASETS=${RISE_DATASETS_DIR}" TIMEOUT 900)
endfunction()

# rise_use_allocator(TARGET): an executable allocates through jemalloc with
# huge pages (apps/allocator.cc) when RISE_JEMALLOC_LIBRARY is set.
function(rise_use_allocator target)
  if(RISE_JEMALLOC_LIBRARY)
    target_sources(${target} PRIVATE ${PROJECT_SOURCE_DIR}/apps/allocator.cc)
    target_link_libraries(${target} PRIVATE ${RISE_JEMALLOC_LIBRARY})
  endif()
endfunction()
