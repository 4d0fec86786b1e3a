// SPDX-License-Identifier: BSD-3-Clause
// The rise command: subcommands bal, bench, generate-bal, spheres, posegraph, sfm.
#include <malloc.h>

#include <cstdio>
#include <cstdlib>
#include <string>

#include <Eigen/Core>
#include <opencv2/core/utils/logger.hpp>
#include <opencv2/core/version.hpp>

#include "commands.h"

int main(int argc, char** argv) {
  // An incremental update allocates and frees tangent-sized vectors (0.5 MB
  // at 60k variables); glibc returns such blocks to the kernel each time and
  // page-faults them back in, measured at ~8% of an online BA run on this
  // kind of VM. Keep them in the heap (32 MB is glibc's largest threshold).
  mallopt(M_MMAP_THRESHOLD, 32 << 20);
  mallopt(M_TRIM_THRESHOLD, 256 << 20);
  // OpenCV's and FFmpeg's own logging (a video backend's assertions when a
  // file is not a video) would speak before rise's one-line error naming the
  // file. Silent unless the user asks for it with OpenCV's own variables.
  if (std::getenv("OPENCV_LOG_LEVEL") == nullptr) {
    cv::utils::logging::setLogLevel(cv::utils::logging::LOG_LEVEL_SILENT);
  }
  setenv("OPENCV_FFMPEG_LOGLEVEL", "-8", /*overwrite=*/0);  // AV_LOG_QUIET
  CLI::App app{"rise: robust incremental least squares (RISE, Rosen/Kaess/Leonard ICRA 2012) for bundle adjustment"};
  app.require_subcommand(1);
  // What a bug report needs: rise's version and the libraries' it was built with.
  app.set_version_flag("--version", std::string("rise ") + RISE_VERSION + " (Eigen " +
                                        std::to_string(EIGEN_WORLD_VERSION) + "." +
                                        std::to_string(EIGEN_MAJOR_VERSION) + "." +
                                        std::to_string(EIGEN_MINOR_VERSION) + ", OpenCV " + CV_VERSION + ")");
  int exit_code = 0;
  rise::app::RegisterBal(&app, &exit_code);
  rise::app::RegisterBench(&app, &exit_code);
  rise::app::RegisterGenerateBal(&app, &exit_code);
  rise::app::RegisterSpheres(&app, &exit_code);
  rise::app::RegisterPoseGraph(&app, &exit_code);
  rise::app::RegisterSfm(&app, &exit_code);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? 0 : 2;  // Usage errors exit 2 (STYLE.md, Errors).
  }
  return exit_code;
}
