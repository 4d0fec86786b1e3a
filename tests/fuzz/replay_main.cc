// SPDX-License-Identifier: BSD-3-Clause
// Runs fuzz targets over saved inputs without libFuzzer, so that any compiler
// (and CI, under the sanitizers) replays the corpora and the crashers:
//   rise_fuzz_replay TARGET PATH...   (a PATH that is a folder means its files)
// A broken reader contract aborts; a sanitizer report ends the process too.
#include <algorithm>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "fuzz_targets.h"

namespace {

namespace fs = std::filesystem;

struct Target {
  const char* name;
  int (*run)(const uint8_t*, size_t);
};

constexpr Target kTargets[] = {
    {"bal", rise::fuzz::FuzzBal},
    {"pose_graph", rise::fuzz::FuzzPoseGraph},
    {"colmap_text", rise::fuzz::FuzzColmapText},
    {"calibration", rise::fuzz::FuzzCalibration},
};

}  // namespace

int main(int argc, char** argv) {
  const Target* target = nullptr;
  if (argc >= 2) {
    for (const Target& t : kTargets) {
      if (std::strcmp(argv[1], t.name) == 0) target = &t;
    }
  }
  if (target == nullptr || argc < 3) {
    std::fprintf(stderr, "usage: %s {bal|pose_graph|colmap_text|calibration} PATH...\n", argv[0]);
    return 2;
  }
  std::vector<fs::path> files;
  for (int i = 2; i < argc; ++i) {
    std::error_code ec;
    if (fs::is_directory(argv[i], ec)) {
      for (const fs::directory_entry& e : fs::directory_iterator(argv[i])) {
        if (e.is_regular_file()) files.push_back(e.path());
      }
    } else if (fs::is_regular_file(argv[i], ec)) {
      files.push_back(argv[i]);
    } else {
      std::fprintf(stderr, "%s: no such file or folder\n", argv[i]);
      return 2;
    }
  }
  std::sort(files.begin(), files.end());
  for (const fs::path& file : files) {
    std::ifstream in(file, std::ios::binary);
    const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    if (!in.eof() && in.fail()) {
      std::fprintf(stderr, "%s: cannot read\n", file.c_str());
      return 2;
    }
    target->run(reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size());
  }
  std::printf("%s: %zu inputs replayed, every reader contract held\n", target->name, files.size());
  return 0;
}
