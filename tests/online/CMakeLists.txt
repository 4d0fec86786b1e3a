# SPDX-License-Identifier: BSD-3-Clause
rise_add_test(NAME online/feeds_test SRCS feeds_test.cc DEPS rise::core rise::model rise::solve rise::io rise::online)
rise_add_test(NAME online/bal_feed_test SRCS bal_feed_test.cc DEPS rise::core rise::model rise::solve rise::io rise::online)
rise_add_test(NAME online/solve_test SRCS solve_test.cc DEPS rise::io rise::online)
# The whole sphere2500 feed: minutes under the sanitizers (see scripts/test.sh).
set_tests_properties(online/feeds_test PROPERTIES LABELS "heavy")
