# SPDX-License-Identifier: BSD-3-Clause
# bal_test writes bzip2 files itself (truncated and concatenated streams), so it links libbz2 directly.
rise_add_test(NAME io/bal_test SRCS bal_test.cc DEPS rise::core rise::model rise::io BZip2::BZip2)
rise_add_test(NAME io/atomic_file_test SRCS atomic_file_test.cc DEPS rise::io)
rise_add_test(NAME io/ply_test SRCS ply_test.cc DEPS rise::core rise::io)
rise_add_test(NAME io/synthetic_bal_test SRCS synthetic_bal_test.cc DEPS rise::core rise::model rise::io)
rise_add_test(NAME io/pose_graph_test SRCS pose_graph_test.cc DEPS rise::core rise::model rise::io)
rise_add_test(NAME io/sphere_generator_test SRCS sphere_generator_test.cc DEPS rise::core rise::model rise::io)
rise_add_test(NAME io/colmap_text_test SRCS colmap_text_test.cc DEPS rise::io)
