# SPDX-License-Identifier: BSD-3-Clause
rise_add_test(NAME model/robust_kernel_test SRCS robust_kernel_test.cc DEPS rise::core rise::model rise_testing_model)
rise_add_test(NAME model/problem_test SRCS problem_test.cc DEPS rise::core rise::model rise_testing_model)
rise_add_test(NAME model/bal_reprojection_factor_test SRCS bal_reprojection_factor_test.cc DEPS rise::core rise::model rise_testing_model)
rise_add_test(NAME model/se3_factors_test SRCS se3_factors_test.cc DEPS rise::core rise::model rise_testing_model)
rise_add_test(NAME model/euler_pose_factors_test SRCS euler_pose_factors_test.cc DEPS rise::core rise::model)
# Links OpenCV only to compare with cv::projectPoints; rise_model itself does not use it.
rise_add_test(NAME model/pinhole_reprojection_factor_test SRCS pinhole_reprojection_factor_test.cc
  DEPS rise::core rise::model rise::solve rise_testing_model opencv_core opencv_calib3d)
rise_add_test(NAME model/reduced_intrinsics_factor_test SRCS reduced_intrinsics_factor_test.cc DEPS rise::core rise::model rise_testing_model)
