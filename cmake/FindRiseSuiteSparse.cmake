# SPDX-License-Identifier: BSD-3-Clause
# Debian 12's SuiteSparse 5.12 ships no CMake config. Ceres's config already
# defines SuiteSparse::<COMPONENT> targets; this module defines the ones still
# missing from the plain headers and libraries, so rise links the same copies.
set(_rise_ss_components CHOLMOD SPQR COLAMD CCOLAMD AMD CAMD Config)
set(_rise_ss_lib_CHOLMOD cholmod)
set(_rise_ss_lib_SPQR spqr)
set(_rise_ss_lib_COLAMD colamd)
set(_rise_ss_lib_CCOLAMD ccolamd)
set(_rise_ss_lib_AMD amd)
set(_rise_ss_lib_CAMD camd)
set(_rise_ss_lib_Config suitesparseconfig)
find_path(RISE_SUITESPARSE_INCLUDE_DIR cholmod.h PATH_SUFFIXES suitesparse)
foreach(c ${_rise_ss_components})
  if(NOT TARGET SuiteSparse::${c})
    find_library(RISE_SUITESPARSE_${c}_LIBRARY ${_rise_ss_lib_${c}})
    if(NOT RISE_SUITESPARSE_${c}_LIBRARY OR NOT RISE_SUITESPARSE_INCLUDE_DIR)
      message(FATAL_ERROR "SuiteSparse ${c} not found: install libsuitesparse-dev")
    endif()
    add_library(SuiteSparse::${c} UNKNOWN IMPORTED)
    set_target_properties(SuiteSparse::${c} PROPERTIES
      IMPORTED_LOCATION "${RISE_SUITESPARSE_${c}_LIBRARY}"
      INTERFACE_INCLUDE_DIRECTORIES "${RISE_SUITESPARSE_INCLUDE_DIR}")
  endif()
endforeach()
