// SPDX-License-Identifier: BSD-3-Clause
#include "file_bytes.h"

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <memory>

namespace rise::internal {
namespace {

struct FileCloser {
  void operator()(std::FILE* f) const { std::fclose(f); }
};

}  // namespace

Result<std::string> ReadWholeFile(const std::filesystem::path& path) {
  errno = 0;
  std::unique_ptr<std::FILE, FileCloser> file(std::fopen(path.c_str(), "rb"));
  if (!file) return Status::IoError(path.string() + ": cannot open: " + std::strerror(errno));
  // Chunked reads rather than seek/tell: works for pipes and /dev/stdin too.
  std::string data;
  constexpr size_t kChunk = size_t{1} << 20;
  for (;;) {
    const size_t old_size = data.size();
    data.resize(old_size + kChunk);
    const size_t n = std::fread(&data[old_size], 1, kChunk, file.get());
    data.resize(old_size + n);
    if (n < kChunk) {
      if (std::ferror(file.get())) return Status::IoError(path.string() + ": cannot read: " + std::strerror(errno));
      break;
    }
  }
  return data;
}

}  // namespace rise::internal
