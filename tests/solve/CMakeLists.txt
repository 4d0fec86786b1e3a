# SPDX-License-Identifier: BSD-3-Clause
rise_add_test(NAME solve/trust_region_test SRCS trust_region_test.cc DEPS rise::solve)
rise_add_test(NAME solve/batch_solvers_test SRCS batch_solvers_test.cc DEPS rise::core rise::model rise::solve rise::io)
rise_add_test(NAME solve/method_test SRCS method_test.cc DEPS rise::model rise::solve rise::io)
rise_add_test(NAME solve/degeneracy_test SRCS degeneracy_test.cc DEPS rise::core rise::model rise::solve rise::io)
# Accuracy regression on the staged BAL problems (expected values in bal_expected.json).
rise_add_test(NAME solve/bal_regression_test SRCS bal_regression_test.cc
              DEPS rise::solve rise::io nlohmann_json::nlohmann_json)
# Minutes under the sanitizers (whole real problems, and Ceres); scripts/test.sh
# runs "heavy" tests in the Release pass only.
set_tests_properties(solve/bal_regression_test PROPERTIES LABELS "heavy")
rise_add_test(NAME solve/incremental_test SRCS incremental_test.cc DEPS rise::core rise::model rise::solve INTERNAL)
rise_add_test(NAME solve/incremental_invariants_test SRCS incremental_invariants_test.cc DEPS rise::core rise::model rise::solve rise::io INTERNAL)
rise_add_test(NAME solve/numerical_fault_test SRCS numerical_fault_test.cc DEPS rise::model rise::solve)
rise_add_test(NAME solve/covariance_test SRCS covariance_test.cc DEPS rise::model rise::linear rise::solve rise::io)
