// SPDX-License-Identifier: BSD-3-Clause
#include "external_tool.h"

#include <cerrno>
#include <cstdlib>
#include <fcntl.h>
#include <filesystem>
#include <sys/wait.h>
#include <unistd.h>

namespace rise::app {
namespace {

namespace fs = std::filesystem;

constexpr size_t kKeep = 4096;

}  // namespace

int RunTool(const std::vector<std::string>& argv, std::string* output) {
  output->clear();
  if (argv.empty()) return 127;
  int fds[2];
  if (::pipe(fds) != 0) return 127;
  const pid_t pid = ::fork();
  if (pid < 0) {
    ::close(fds[0]);
    ::close(fds[1]);
    return 127;
  }
  if (pid == 0) {
    // Child: only async-signal-safe calls until exec.
    const int null_fd = ::open("/dev/null", O_RDONLY);
    if (null_fd >= 0) ::dup2(null_fd, 0);
    ::dup2(fds[1], 1);
    ::dup2(fds[1], 2);
    ::close(fds[0]);
    ::close(fds[1]);
    std::vector<char*> args;
    for (const std::string& a : argv) args.push_back(const_cast<char*>(a.c_str()));
    args.push_back(nullptr);
    ::execvp(args[0], args.data());
    static const char kMessage[] = "cannot start the program\n";
    ssize_t ignored = ::write(2, kMessage, sizeof(kMessage) - 1);
    (void)ignored;
    ::_exit(127);
  }
  ::close(fds[1]);
  char buf[4096];
  for (;;) {
    const ssize_t got = ::read(fds[0], buf, sizeof(buf));
    if (got < 0 && errno == EINTR) continue;
    if (got <= 0) break;
    output->append(buf, static_cast<size_t>(got));
    if (output->size() > 2 * kKeep) output->erase(0, output->size() - kKeep);
  }
  ::close(fds[0]);
  if (output->size() > kKeep) output->erase(0, output->size() - kKeep);
  while (!output->empty() && (output->back() == '\n' || output->back() == '\r')) output->pop_back();
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0) {
    if (errno != EINTR) return 127;
  }
  if (WIFEXITED(status)) return WEXITSTATUS(status);
  if (WIFSIGNALED(status)) return 128 + WTERMSIG(status);
  return 127;
}

Result<std::string> FindPythonWith(const std::string& module) {
  std::vector<std::string> candidates;
  if (const char* py = std::getenv("RISE_PYTHON"); py != nullptr && *py != '\0') candidates.push_back(py);
  candidates.push_back("python3");
  candidates.push_back("/usr/bin/python3");
  bool any_started = false;
  std::string tried;
  for (const std::string& python : candidates) {
    std::string output;
    const int code = RunTool({python, "-c", "import " + module}, &output);
    if (code == 0) return python;
    any_started = any_started || code != 127;
    tried += (tried.empty() ? "" : ", ") + python;
  }
  if (!any_started) {
    return Status::InvalidArgument("python3 was not found (tried " + tried +
                                   "); install it (Debian: apt-get install python3 python3-" + module + ")");
  }
  return Status::InvalidArgument("no python3 can import " + module + " (tried " + tried +
                                 "; Debian: apt-get install python3-" + module + ", or set RISE_PYTHON)");
}

Result<std::string> FindPlotScript(const std::string& name) {
  std::vector<fs::path> candidates;
  if (const char* dir = std::getenv("RISE_SCRIPTS_DIR"); dir != nullptr && *dir != '\0') {
    candidates.push_back(fs::path(dir) / name);
  }
  std::error_code ec;
  const fs::path self = fs::read_symlink("/proc/self/exe", ec);
  if (!ec) candidates.push_back(self.parent_path().parent_path() / "share" / "rise" / name);
#ifdef RISE_SOURCE_DIR
  candidates.push_back(fs::path(RISE_SOURCE_DIR) / "scripts" / name);
#endif
  std::string looked;
  for (const fs::path& p : candidates) {
    if (fs::is_regular_file(p, ec)) return p.string();
    looked += (looked.empty() ? "" : ", ") + p.string();
  }
  return Status::InvalidArgument("cannot find " + name + " (looked in " + looked + "; set RISE_SCRIPTS_DIR)");
}

}  // namespace rise::app
