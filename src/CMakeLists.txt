# SPDX-License-Identifier: BSD-3-Clause
rise_add_library(core
  SRCS core/check.cc core/so3.cc core/camera.cc core/parallel.cc core/se3.cc core/triangulation.cc core/statistics.cc
  DEPS Eigen3::Eigen Threads::Threads)

rise_add_library(model
  SRCS model/robust_kernel.cc model/problem.cc model/bal_reprojection_factor.cc model/se3_factors.cc
       model/euler_pose_factors.cc model/pinhole_reprojection_factor.cc model/reduced_intrinsics_factor.cc
  DEPS rise::core)

rise_add_library(linear
  SRCS linear/block_jacobian.cc linear/schur_complement.cc linear/cholmod_cholesky.cc linear/sparse_qr.cc linear/marginals.cc
       linear/square_root_factor.cc linear/schur_square_root_factor.cc linear/schur_point_blocks.cc linear/schur_factor_passes.cc linear/schur_local_model.cc linear/schur_kernels.cc linear/sparse_cholesky.cc
  DEPS rise::model
  PRIVATE_DEPS SuiteSparse::CHOLMOD SuiteSparse::SPQR SuiteSparse::COLAMD SuiteSparse::CCOLAMD SuiteSparse::AMD SuiteSparse::Config)

rise_add_library(solve
  SRCS solve/summary.cc solve/method.cc solve/trust_region.cc solve/batch_engine.cc solve/batch_solvers.cc solve/ceres_reference.cc solve/ceres_problem.cc solve/ceres_covariance.cc
       solve/incremental.cc solve/incremental_step.cc solve/incremental_proposal.cc solve/incremental_options.cc solve/incremental_refine.cc solve/incremental_system.cc solve/refine_alone.cc
       solve/covariance.cc solve/incremental_covariance.cc
  DEPS rise::model rise::linear
  PRIVATE_DEPS Ceres::ceres)

rise_add_library(io
  SRCS io/atomic_file.cc io/file_bytes.cc io/text_tokens.cc io/bal.cc io/ply.cc io/synthetic_bal.cc io/pose_graph.cc
       io/pose_graph_information.cc io/pose_graph_writer.cc io/sphere_generator.cc io/colmap_text.cc
  DEPS rise::model
  PRIVATE_DEPS BZip2::BZip2)

# Online runs that feed problems to the incremental solvers step by step, and
# Solve() for BAL problems and pose graphs with any method.
rise_add_library(online
  SRCS online/feeds.cc online/posegraph_feed.cc online/bal_feed.cc online/solve.cc
  DEPS rise::io rise::solve)

# rise sfm: calibration files, synthetic image sequences, images and frame
# sources, features and tracks (OpenCV), and the incremental reconstruction
# fed to RISE (cameras, scene, two-view pairs, loop detection, registration,
# re-triangulation, batch polish). OpenCV is private: the public headers use
# rise's own Image and DescriptorMatrix.
rise_add_library(sfm
  SRCS sfm/image.cc sfm/opencv_views.cc sfm/calibration.cc sfm/synthetic_sequence.cc sfm/tracks.cc sfm/features.cc sfm/vlfeat_sift.cc
       sfm/frame_source.cc sfm/cameras.cc sfm/scene.cc sfm/two_view.cc sfm/registration.cc sfm/retriangulation.cc
       sfm/batch_polish.cc sfm/incremental_sfm.cc sfm/export.cc sfm/loop_detection.cc
  DEPS rise::model rise::io rise::solve rise::online
  PRIVATE_DEPS opencv_core opencv_imgproc opencv_imgcodecs opencv_videoio opencv_flann opencv_features2d opencv_calib3d
               PkgConfig::LIBEXIF VLFeat::VLFeat)

add_library(rise INTERFACE)
add_library(rise::rise ALIAS rise)
target_link_libraries(rise INTERFACE rise_core rise_model rise_linear rise_solve rise_io rise_online rise_sfm)
set_target_properties(rise PROPERTIES EXPORT_NAME rise)
install(TARGETS rise EXPORT riseTargets)
