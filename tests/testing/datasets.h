// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_TESTS_TESTING_DATASETS_H_
#define RISE_TESTS_TESTING_DATASETS_H_

#include <filesystem>
#include <optional>
#include <string>

namespace rise::testing {

// The real datasets folder: $RISE_DATASETS, else ../shared/datasets beside the repo.
std::filesystem::path DatasetsDir();

// DatasetsDir() / relative if it exists; nullopt otherwise (the caller skips
// with a message naming the missing path).
std::optional<std::filesystem::path> FindDataset(const std::string& relative);

// The repository's own folder (for datasets/ and the bundled default problem).
std::filesystem::path SourceDir();

}  // namespace rise::testing

// Skips the current test with a clear message when a real dataset is absent.
#define RISE_REQUIRE_DATASET(var, relative)                                                        \
  const auto var##_opt = ::rise::testing::FindDataset(relative);                                   \
  if (!var##_opt) {                                                                                \
    GTEST_SKIP() << "dataset " << (::rise::testing::DatasetsDir() / (relative)).string()           \
                 << " is absent (set RISE_DATASETS to the shared datasets folder)";                \
  }                                                                                                \
  const std::filesystem::path var = *var##_opt

#endif  // RISE_TESTS_TESTING_DATASETS_H_
