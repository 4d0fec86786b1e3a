# SPDX-License-Identifier: BSD-3-Clause
rise_add_test(NAME solve/trust_region_test SRCS trust_region_test.cc DEPS rise::rise)
rise_add_test(NAME solve/batch_solvers_test SRCS batch_solvers_test.cc DEPS rise::rise)
rise_add_test(NAME solve/degeneracy_test SRCS degeneracy_test.cc DEPS rise::rise)
# Written alongside (accuracy regression on the staged BAL problems).
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/bal_regression_test.cc)
  rise_add_test(NAME solve/bal_regression_test SRCS bal_regression_test.cc
                DEPS rise::rise nlohmann_json::nlohmann_json)
endif()
