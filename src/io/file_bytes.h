// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_SRC_IO_FILE_BYTES_H_
#define RISE_SRC_IO_FILE_BYTES_H_

#include <filesystem>
#include <string>

#include "rise/core/status.h"

namespace rise::internal {

// The whole file as bytes, read in chunks (works for pipes and /dev/stdin).
// IoError "path: cannot open: ..." / "path: cannot read: ..." otherwise.
Result<std::string> ReadWholeFile(const std::filesystem::path& path);

}  // namespace rise::internal

#endif  // RISE_SRC_IO_FILE_BYTES_H_
