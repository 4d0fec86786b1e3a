// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_APPS_SFM_MODULE_H_
#define RISE_APPS_SFM_MODULE_H_

// `rise sfm` and `rise bench sfm` live in a module (rise-sfm.so) that the
// rise command loads only when a command line needs them: OpenCV's image and
// video readers bring in some 240 shared libraries (GDAL, GDCM, FFmpeg), and
// loading them cost every other command 0.18 s before it did anything.

#include <CLI/CLI.hpp>

namespace rise::app {

// What rise and the module check of each other before the module touches
// rise's CLI::App: the same rise version and the same CLI11 object layout.
struct SfmModuleAbi {
  const char* rise_version;
  unsigned long app_size;
};

// The module's entry point (extern "C", so that dlsym finds it by this name):
// registers sfm on `app` and sfm under `bench`, and returns OpenCV's version
// for --version; nullptr when `abi` is not the module's own.
using RegisterSfmModuleFn = const char* (*)(const SfmModuleAbi* abi, CLI::App* app, CLI::App* bench, int* exit_code);
inline constexpr const char* kRegisterSfmModuleSymbol = "rise_register_sfm_module";

}  // namespace rise::app

#endif  // RISE_APPS_SFM_MODULE_H_
