# SPDX-License-Identifier: BSD-3-Clause
rise_add_test(NAME linear/block_jacobian_test SRCS block_jacobian_test.cc DEPS rise::model rise::linear rise::io)
rise_add_test(NAME linear/schur_test SRCS schur_test.cc DEPS rise::model rise::linear rise::io)
rise_add_test(NAME linear/square_root_factor_test SRCS square_root_factor_test.cc DEPS rise::linear)
rise_add_test(NAME linear/marginals_test SRCS marginals_test.cc DEPS rise::linear)
rise_add_test(NAME linear/schur_kernels_test SRCS schur_kernels_test.cc DEPS rise::linear INTERNAL)
