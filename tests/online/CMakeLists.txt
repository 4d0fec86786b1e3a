# SPDX-License-Identifier: BSD-3-Clause
rise_add_test(NAME online/feeds_test SRCS feeds_test.cc DEPS rise::rise)
