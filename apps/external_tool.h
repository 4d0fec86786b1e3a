// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_APPS_EXTERNAL_TOOL_H_
#define RISE_APPS_EXTERNAL_TOOL_H_

#include <string>
#include <vector>

#include "rise/core/status.h"
#include "rise/io/atomic_file.h"

namespace rise::app {

// Runs argv[0] (looked up in PATH) with the arguments, no shell, stdin from
// /dev/null; stdout and stderr together go to *output (last 4 KiB). Returns
// the exit code, 127 if the program could not be started, 128 + signal if it
// was killed.
int RunTool(const std::vector<std::string>& argv, std::string* output);

// The first interpreter among $RISE_PYTHON, python3 (PATH) and
// /usr/bin/python3 (Debian's, which a pyenv or venv python3 in PATH may hide)
// for which `-c "import <module>"` succeeds; else a message saying what is
// missing and how to install it on Debian.
Result<std::string> FindPythonWith(const std::string& module);

// The path of a helper script shipped with rise: $RISE_SCRIPTS_DIR/<name>,
// <binary dir>/../share/rise/<name> (installed), or the source tree's
// scripts/<name>; NotFound-style InvalidArgument naming the places looked in.
Result<std::string> FindPlotScript(const std::string& name);

// --plot FILE of the commands: matplotlib via one of rise's scripts.
struct PlotTool {
  std::string python, script;
};
// Checks FILE's extension (.svg or .png: else a usage error, 2) and finds the
// script and a python with matplotlib (else 1), printing the error; 0 when
// *tool is ready. Run before any work, so a missing tool costs nothing.
int PreparePlot(const std::string& command, const std::string& file, const std::string& script, PlotTool* tool);
// Renders the CSV texts (the script's inputs, in order) with the tool into a
// scratch file, then stages its bytes at `file` (published with the
// command's other outputs, or not at all).
Status StagePlot(const PlotTool& tool, const std::vector<std::string>& csv_texts, const std::string& file,
                 FileTransaction* outputs);

}  // namespace rise::app

#endif  // RISE_APPS_EXTERNAL_TOOL_H_
