# SPDX-License-Identifier: BSD-3-Clause
rise_add_test(NAME core/so3_test SRCS so3_test.cc DEPS rise::core rise_testing_model)
rise_add_test(NAME core/camera_test SRCS camera_test.cc DEPS rise::core rise_testing_model)
rise_add_test(NAME core/parallel_test SRCS parallel_test.cc DEPS rise::core)
rise_add_test(NAME core/se3_test SRCS se3_test.cc DEPS rise::core rise::model)
rise_add_test(NAME core/triangulation_test SRCS triangulation_test.cc DEPS rise::core)
rise_add_test(NAME core/statistics_test SRCS statistics_test.cc DEPS rise::core)
