// SPDX-License-Identifier: BSD-3-Clause
// rise-sfm.so: the commands that need OpenCV (apps/sfm_module.h says why).
#include <cstdlib>
#include <cstring>

#include <opencv2/core/utils/logger.hpp>
#include <opencv2/core/version.hpp>

#include "commands.h"
#include "sfm_module.h"

extern "C" __attribute__((visibility("default"))) const char* rise_register_sfm_module(
    const rise::app::SfmModuleAbi* abi, CLI::App* app, CLI::App* bench, int* exit_code) {
  if (abi == nullptr || std::strcmp(abi->rise_version, RISE_VERSION) != 0 || abi->app_size != sizeof(CLI::App)) {
    return nullptr;
  }
  // OpenCV's and FFmpeg's own logging (a video backend's assertions when a
  // file is not a video) would speak before rise's one-line error naming the
  // file. Silent unless the user asks for it with OpenCV's own variables.
  if (std::getenv("OPENCV_LOG_LEVEL") == nullptr) {
    cv::utils::logging::setLogLevel(cv::utils::logging::LOG_LEVEL_SILENT);
  }
  setenv("OPENCV_FFMPEG_LOGLEVEL", "-8", /*overwrite=*/0);  // AV_LOG_QUIET
  rise::app::RegisterSfm(app, exit_code);
  if (bench != nullptr) rise::app::RegisterBenchSfm(bench, exit_code);
  return CV_VERSION;
}
