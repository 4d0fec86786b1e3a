// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_IO_ATOMIC_FILE_H_
#define RISE_IO_ATOMIC_FILE_H_

#include <filesystem>
#include <functional>
#include <ostream>

#include "rise/core/status.h"

namespace rise {

// Calls write(stream) on a temporary file in path's directory, then renames it
// onto `path`. If write returns an error, the stream fails, or the rename
// fails, the temporary is removed and `path` is left exactly as it was.
Status WriteFileAtomically(const std::filesystem::path& path,
                           const std::function<Status(std::ostream&)>& write,
                           bool binary = false);

}  // namespace rise

#endif  // RISE_IO_ATOMIC_FILE_H_
