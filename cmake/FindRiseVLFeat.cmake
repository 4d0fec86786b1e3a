# SPDX-License-Identifier: BSD-3-Clause
# VLFeat's SIFT, the detector COLMAP extracts with on the CPU. Debian 12's
# libvlfeat-dev ships no CMake or pkg-config file: this module defines
# VLFeat::VLFeat from the plain header and library.
if(NOT TARGET VLFeat::VLFeat)
  find_path(RISE_VLFEAT_INCLUDE_DIR vl/sift.h)
  find_library(RISE_VLFEAT_LIBRARY vl)
  if(NOT RISE_VLFEAT_INCLUDE_DIR OR NOT RISE_VLFEAT_LIBRARY)
    message(FATAL_ERROR "VLFeat not found: install libvlfeat-dev")
  endif()
  add_library(VLFeat::VLFeat UNKNOWN IMPORTED)
  set_target_properties(VLFeat::VLFeat PROPERTIES IMPORTED_LOCATION "${RISE_VLFEAT_LIBRARY}"
                                                 INTERFACE_INCLUDE_DIRECTORIES "${RISE_VLFEAT_INCLUDE_DIR}")
endif()
