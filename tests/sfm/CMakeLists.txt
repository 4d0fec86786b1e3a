# SPDX-License-Identifier: BSD-3-Clause
# Writes JPEGs with EXIF (libexif, OpenCV) to check ExifFocalLengthPx.
rise_add_test(NAME sfm/calibration_test SRCS calibration_test.cc DEPS rise::sfm opencv_core opencv_imgcodecs PkgConfig::LIBEXIF)
# Links OpenCV and nlohmann_json to check the images with SIFT and to parse the ground truth.
rise_add_test(NAME sfm/synthetic_sequence_test SRCS synthetic_sequence_test.cc
  DEPS rise::core rise::model rise::sfm rise_testing_sfm opencv_core opencv_imgproc opencv_imgcodecs opencv_features2d nlohmann_json::nlohmann_json)
rise_add_test(NAME sfm/tracks_test SRCS tracks_test.cc DEPS rise::sfm)
rise_add_test(NAME sfm/incremental_sfm_test SRCS incremental_sfm_test.cc DEPS rise::core rise::model rise::sfm rise_testing_sfm INTERNAL)
# Links OpenCV to compare with SIFT run directly and to write test images.
rise_add_test(NAME sfm/features_test SRCS features_test.cc
  DEPS rise::core rise::sfm rise_testing_sfm opencv_core opencv_imgproc opencv_imgcodecs opencv_features2d)
rise_add_test(NAME sfm/registration_test SRCS registration_test.cc DEPS rise::sfm INTERNAL)
rise_add_test(NAME sfm/scene_test SRCS scene_test.cc DEPS rise::core rise::sfm INTERNAL)
# Links OpenCV to write the images and the video it reads back.
rise_add_test(NAME sfm/frame_source_test SRCS frame_source_test.cc
  DEPS rise::sfm opencv_core opencv_imgcodecs opencv_videoio)
# rise::sfm alone: OpenCV must not be needed to include its headers.
rise_add_test(NAME sfm/public_headers_test SRCS public_headers_test.cc DEPS rise::sfm)
rise_add_test(NAME sfm/loop_detection_test SRCS loop_detection_test.cc DEPS rise::sfm INTERNAL)
rise_add_test(NAME sfm/forward_motion_test SRCS forward_motion_test.cc DEPS rise::core rise::sfm)
# 16 rendered views: minutes under the sanitizers (see tests/solve/CMakeLists.txt).
set_tests_properties(sfm/forward_motion_test PROPERTIES LABELS "heavy")
# Links VLFeat to run its own pyramid beside rise's.
rise_add_test(NAME sfm/vlfeat_sift_test SRCS vlfeat_sift_test.cc
  DEPS rise::sfm rise_testing_sfm opencv_core opencv_imgproc VLFeat::VLFeat INTERNAL)
