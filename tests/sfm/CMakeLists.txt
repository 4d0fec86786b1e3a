# SPDX-License-Identifier: BSD-3-Clause
rise_add_test(NAME sfm/calibration_test SRCS calibration_test.cc DEPS rise::rise)
