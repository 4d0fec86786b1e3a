// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_IO_ATOMIC_FILE_H_
#define RISE_IO_ATOMIC_FILE_H_

#include <filesystem>
#include <functional>
#include <ostream>
#include <string>
#include <utility>
#include <vector>

#include "rise/core/status.h"

namespace rise {

// Whether `path` can be written before any work is spent on it: its folder
// exists and is writable and `path` is not a folder. IoError "path: cannot
// write: ..." naming what is missing otherwise.
Status CheckWritable(const std::filesystem::path& path);
// The same for an output folder that is created if missing: `dir` is a
// writable folder, or its nearest existing ancestor is.
Status CheckWritableFolder(const std::filesystem::path& dir);

// Calls write(stream) on a temporary file in path's directory, then renames it
// onto `path`. If write returns an error, the stream fails, or the rename
// fails, the temporary is removed and `path` is left exactly as it was.
Status WriteFileAtomically(const std::filesystem::path& path,
                           const std::function<Status(std::ostream&)>& write,
                           bool binary = false);

// Several outputs published together (a command's BAL, PLY and report): Add
// writes each to a temporary beside its path; Commit renames them all onto
// their paths. If an Add fails, or the transaction is destroyed uncommitted,
// every temporary is removed and no target is touched.
class FileTransaction {
 public:
  FileTransaction() = default;
  FileTransaction(const FileTransaction&) = delete;
  FileTransaction& operator=(const FileTransaction&) = delete;
  ~FileTransaction();

  Status Add(const std::filesystem::path& path,
             const std::function<Status(std::ostream&)>& write,
             bool binary = false);
  // Stages `text` as the whole of `path` (reports, tables, CSV; any bytes,
  // e.g. an image, with binary).
  Status AddText(const std::filesystem::path& path, const std::string& text, bool binary = false);
  // Renames in Add order. A rename can only fail for reasons outside rise
  // (e.g. the directory vanished); the remaining temporaries are then removed.
  Status Commit();

 private:
  std::vector<std::pair<std::filesystem::path, std::filesystem::path>> staged_;  // (temporary, target)
};

}  // namespace rise

#endif  // RISE_IO_ATOMIC_FILE_H_
