# SPDX-License-Identifier: BSD-3-Clause
# Python bindings: the `rise` package (pure-Python __init__ plus the _rise
# extension), laid out in ${CMAKE_BINARY_DIR}/python so that
# PYTHONPATH=<build>/python imports it from the build tree.
find_package(pybind11 2.6 CONFIG REQUIRED)
# NO_EXTRAS: no LTO (a serial link step on CI for little gain in a thin wrapper).
pybind11_add_module(_rise MODULE NO_EXTRAS rise_python.cc)
target_link_libraries(_rise PRIVATE rise::rise)
target_compile_options(_rise PRIVATE ${RISE_WARNINGS})
set(RISE_PYTHON_PACKAGE_DIR ${CMAKE_BINARY_DIR}/python/rise)
set_target_properties(_rise PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${RISE_PYTHON_PACKAGE_DIR})
configure_file(rise/__init__.py ${RISE_PYTHON_PACKAGE_DIR}/__init__.py COPYONLY)

# Installed where the interpreter looks under the prefix: on Debian
# PREFIX/lib/python3.X/dist-packages (in sys.path for /usr/local and /usr).
if(NOT RISE_PYTHON_INSTALL_DIR)
  execute_process(
    COMMAND ${PYTHON_EXECUTABLE} -c
      "import sys, sysconfig; d = 'dist-packages' if 'dist-packages' in sysconfig.get_path('platlib') else 'site-packages'; print(f'lib/python{sys.version_info[0]}.{sys.version_info[1]}/{d}')"
    OUTPUT_VARIABLE RISE_PYTHON_INSTALL_DIR OUTPUT_STRIP_TRAILING_WHITESPACE)
endif()
install(TARGETS _rise LIBRARY DESTINATION ${RISE_PYTHON_INSTALL_DIR}/rise)
install(FILES rise/__init__.py DESTINATION ${RISE_PYTHON_INSTALL_DIR}/rise)

if(RISE_BUILD_TESTS)
  add_test(NAME python/pytest
           COMMAND ${PYTHON_EXECUTABLE} -m pytest -q -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/tests)
  set_tests_properties(python/pytest PROPERTIES
    ENVIRONMENT "PYTHONPATH=${CMAKE_BINARY_DIR}/python;RISE_DATASETS=${RISE_DATASETS_DIR};RISE_CLI=$<TARGET_FILE:rise_cli>")
endif()
