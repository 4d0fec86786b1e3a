// SPDX-License-Identifier: BSD-3-Clause
#include "testing/datasets.h"

#include <cstdlib>

namespace rise::testing {

std::filesystem::path DatasetsDir() {
  if (const char* env = std::getenv("RISE_DATASETS"); env != nullptr && *env != '\0') return env;
  return std::filesystem::path(RISE_SOURCE_DIR) / ".." / "shared" / "datasets";
}

std::optional<std::filesystem::path> FindDataset(const std::string& relative) {
  const std::filesystem::path p = DatasetsDir() / relative;
  std::error_code ec;
  if (std::filesystem::exists(p, ec)) return p;
  return std::nullopt;
}

std::filesystem::path SourceDir() { return RISE_SOURCE_DIR; }

}  // namespace rise::testing
