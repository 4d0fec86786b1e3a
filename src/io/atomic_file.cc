// SPDX-License-Identifier: BSD-3-Clause
#include "rise/io/atomic_file.h"

#include <fcntl.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstring>
#include <fstream>
#include <string>
#include <system_error>

namespace rise {
namespace {

namespace fs = std::filesystem;

// Creates `tmp` with O_EXCL so that we never truncate a file we did not make
// (a stale temporary of a dead process that had our pid, or a user's file that
// happens to have that name). Returns 0 or errno.
int CreateExclusive(const fs::path& tmp) {
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
  if (fd < 0) return errno;
  ::close(fd);
  return 0;
}

// Flushes the temporary's data to disk before the rename, so that a crash
// right after the rename cannot leave `path` empty (delayed allocation).
// Best effort: a filesystem that cannot fsync still gets the atomic rename.
void SyncFile(const fs::path& tmp) {
  const int fd = ::open(tmp.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return;
  ::fsync(fd);
  ::close(fd);
}

Status WritableFolder(const fs::path& shown, const fs::path& dir) {
  std::error_code ec;
  if (!fs::exists(dir, ec)) return Status::IoError(shown.string() + ": cannot write: folder '" + dir.string() + "' does not exist");
  if (!fs::is_directory(dir, ec)) return Status::IoError(shown.string() + ": cannot write: '" + dir.string() + "' is not a folder");
  if (::access(dir.c_str(), W_OK | X_OK) != 0) {
    return Status::IoError(shown.string() + ": cannot write in folder '" + dir.string() + "': " + std::strerror(errno));
  }
  return Status::Ok();
}

}  // namespace

Status CheckWritable(const fs::path& path) {
  std::error_code ec;
  if (path.empty()) return Status::IoError("cannot write: empty file name");
  if (fs::is_directory(path, ec)) return Status::IoError(path.string() + ": cannot write: is a folder");
  const fs::path dir = path.parent_path().empty() ? fs::path(".") : path.parent_path();
  return WritableFolder(path, dir);
}

Status CheckWritableFolder(const fs::path& dir) {
  std::error_code ec;
  if (dir.empty()) return Status::IoError("cannot write: empty folder name");
  fs::path existing = fs::absolute(dir, ec);
  if (ec) return Status::IoError(dir.string() + ": cannot write: " + ec.message());
  while (!fs::exists(existing, ec) && existing.has_parent_path() && existing.parent_path() != existing) {
    existing = existing.parent_path();
  }
  if (fs::exists(existing, ec) && !fs::is_directory(existing, ec)) {
    return Status::IoError(dir.string() + ": cannot write: '" + existing.string() + "' is not a folder");
  }
  return WritableFolder(dir, existing);
}

Status FileTransaction::AddText(const fs::path& path, const std::string& text, bool binary) {
  return Add(
      path,
      [&](std::ostream& os) {
        os.write(text.data(), static_cast<std::streamsize>(text.size()));
        return Status::Ok();
      },
      binary);
}

Status FileTransaction::Add(const fs::path& path, const std::function<Status(std::ostream&)>& write, bool binary) {
  // pid separates processes, the counter separates threads and calls within
  // one process; the temporary sits beside `path` so that rename() stays on
  // one filesystem and is atomic.
  static std::atomic<unsigned long long> counter{0};
  fs::path tmp;
  int err = EEXIST;
  for (int attempt = 0; attempt < 100 && err == EEXIST; ++attempt) {
    tmp = path;
    tmp += ".tmp." + std::to_string(static_cast<long long>(::getpid())) + "." + std::to_string(counter++);
    err = CreateExclusive(tmp);
  }
  if (err != 0) {
    return Status::IoError(path.string() + ": cannot create temporary file " + tmp.string() + ": " +
                           std::strerror(err));
  }

  // Keep the permissions of a file we replace (rename would otherwise swap in
  // the umask default).
  std::error_code ec;
  const fs::file_status old_status = fs::status(path, ec);
  if (!ec && fs::is_regular_file(old_status)) {
    fs::permissions(tmp, old_status.permissions(), fs::perm_options::replace, ec);
  }

  Status status;
  {
    std::ofstream out(tmp, binary ? std::ios::out | std::ios::trunc | std::ios::binary
                                  : std::ios::out | std::ios::trunc);
    if (!out) {
      status = Status::IoError(path.string() + ": cannot open temporary file " + tmp.string() + " for writing");
    } else {
      try {
        status = write(out);
      } catch (...) {
        // A throwing writer is a bug elsewhere, but it must not leave debris.
        out.close();
        fs::remove(tmp, ec);
        throw;
      }
      if (status.ok()) {
        out.flush();
        if (!out) status = Status::IoError(path.string() + ": write failed (disk full or I/O error?)");
      }
      out.close();
      if (status.ok() && out.fail()) status = Status::IoError(path.string() + ": closing the file failed");
    }
  }
  if (!status.ok()) {
    fs::remove(tmp, ec);
    return status;
  }
  SyncFile(tmp);
  staged_.emplace_back(tmp, path);
  return Status::Ok();
}

Status FileTransaction::Commit() {
  Status status;
  std::error_code ec;
  for (auto& [tmp, target] : staged_) {
    if (status.ok()) {
      fs::rename(tmp, target, ec);
      if (ec) {
        status = Status::IoError(target.string() + ": cannot rename " + tmp.string() + " onto it: " + ec.message());
        fs::remove(tmp, ec);
      }
    } else {
      fs::remove(tmp, ec);
    }
  }
  staged_.clear();
  return status;
}

FileTransaction::~FileTransaction() {
  std::error_code ec;
  for (auto& staged : staged_) fs::remove(staged.first, ec);
}

Status WriteFileAtomically(const fs::path& path, const std::function<Status(std::ostream&)>& write, bool binary) {
  FileTransaction transaction;
  if (Status s = transaction.Add(path, write, binary); !s.ok()) return s;
  return transaction.Commit();
}

}  // namespace rise
