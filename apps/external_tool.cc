// SPDX-License-Identifier: BSD-3-Clause
#include "external_tool.h"

#include "commands.h"

#include <cerrno>
#include <cstdlib>
#include <fcntl.h>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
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

int PreparePlot(const std::string& command, const std::string& file, const std::string& script, PlotTool* tool) {
  const std::string ext = fs::path(file).extension().string();
  if (ext != ".svg" && ext != ".png") {
    PrintError(command, "--plot " + file + ": expected a .svg or .png file name");
    return 2;
  }
  Result<std::string> path = FindPlotScript(script);
  Result<std::string> python = path.ok() ? FindPythonWith("matplotlib") : Result<std::string>(path.status());
  if (!python.ok()) {
    PrintError(command, "--plot: " + python.status().message());
    return 1;
  }
  tool->script = *path;
  tool->python = *python;
  return 0;
}

Status StagePlot(const PlotTool& tool, const std::vector<std::string>& csv_texts, const std::string& file,
                 FileTransaction* outputs) {
  const std::string tag = "rise_plot_" + std::to_string(static_cast<long long>(::getpid()));
  const fs::path dir = fs::temp_directory_path();
  const fs::path image_path = dir / (tag + fs::path(file).extension().string());
  std::vector<std::string> argv = {tool.python, tool.script};
  std::vector<fs::path> scratch;
  std::error_code ec;
  for (size_t k = 0; k < csv_texts.size(); ++k) {
    scratch.push_back(dir / (tag + "_" + std::to_string(k) + ".csv"));
    std::ofstream out(scratch.back(), std::ios::binary | std::ios::trunc);
    out << csv_texts[k];
    if (!out) {
      for (const fs::path& p : scratch) fs::remove(p, ec);
      return Status::IoError(scratch.back().string() + ": cannot write the plot's scratch CSV");
    }
    argv.push_back(scratch.back().string());
  }
  argv.push_back(image_path.string());
  std::string output;
  const int code = RunTool(argv, &output);
  for (const fs::path& p : scratch) fs::remove(p, ec);
  if (code != 0) {
    fs::remove(image_path, ec);
    return Status::IoError("--plot " + file + ": " + tool.script + " failed (exit " + std::to_string(code) +
                           "): " + output);
  }
  std::ifstream in(image_path, std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  fs::remove(image_path, ec);
  if (bytes.empty()) return Status::IoError("--plot " + file + ": " + tool.script + " wrote nothing");
  return outputs->AddText(file, bytes, /*binary=*/true);
}

}  // namespace rise::app
