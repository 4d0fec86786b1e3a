// SPDX-License-Identifier: BSD-3-Clause
// End-to-end tests of the `rise` command line: runs the built binary
// (RISE_CLI_PATH) in a scratch directory and checks exit status, stdout,
// stderr and the files it writes (STYLE.md section 4, "Errors").
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <Eigen/Dense>

#include "rise/io/bal.h"
#include "rise/model/problem.h"
#include "rise/solve/covariance.h"
#include "rise/io/colmap_text.h"
#include "rise/sfm/synthetic_sequence.h"
#include "testing/datasets.h"

#ifndef RISE_CLI_PATH
#error "RISE_CLI_PATH must name the built rise binary"
#endif

namespace rise {
namespace {

namespace fs = std::filesystem;

struct CliResult {
  int exit_code = -1;  // -1 if the process did not exit normally (signal).
  std::string out;
  std::string err;
};

std::string ReadFile(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

void WriteFile(const fs::path& path, const std::string& content) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << content;
  ASSERT_TRUE(out.good()) << "cannot write " << path;
}

// POSIX shell single-quoting.
std::string ShellQuote(const std::string& s) {
  std::string q = "'";
  for (char c : s) {
    if (c == '\'') {
      q += "'\\''";
    } else {
      q += c;
    }
  }
  return q + "'";
}

std::vector<std::string> Lines(const std::string& text) {
  std::vector<std::string> lines;
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);) lines.push_back(line);
  return lines;
}

bool StartsWith(const std::string& s, const std::string& prefix) { return s.compare(0, prefix.size(), prefix) == 0; }

bool Contains(const std::string& s, const std::string& needle) { return s.find(needle) != std::string::npos; }

// Every file name in `dir` (not recursive).
std::set<std::string> ListDir(const fs::path& dir) {
  std::set<std::string> names;
  for (const fs::directory_entry& e : fs::directory_iterator(dir)) names.insert(e.path().filename().string());
  return names;
}

class CliTest : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string pattern = (fs::temp_directory_path() / "rise_cli_test_XXXXXX").string();
    ASSERT_NE(mkdtemp(pattern.data()), nullptr) << "mkdtemp " << pattern;
    dir_ = pattern;
  }

  void TearDown() override {
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }

  // Runs `rise args...` with stdout and stderr captured in files of dir_
  // (`env`: VAR=value words put before the command).
  CliResult Run(const std::vector<std::string>& args, const std::string& env = "") {
    const fs::path out = dir_ / ".stdout";
    const fs::path err = dir_ / ".stderr";
    std::string command = (env.empty() ? "" : "env " + env + " ") + ShellQuote(RISE_CLI_PATH);
    for (const std::string& a : args) command += " " + ShellQuote(a);
    command += " >" + ShellQuote(out.string()) + " 2>" + ShellQuote(err.string()) + " </dev/null";
    CliResult r;
    const int status = std::system(command.c_str());
    if (status != -1 && WIFEXITED(status)) r.exit_code = WEXITSTATUS(status);
    r.out = ReadFile(out);
    r.err = ReadFile(err);
    fs::remove(out);
    fs::remove(err);
    return r;
  }

  // A small synthetic problem written by `rise generate-bal` (fast to solve).
  fs::path Generate(const std::string& name = "scene.bal") {
    const fs::path path = dir_ / name;
    const CliResult r = Run({"generate-bal", path.string(), "--cameras", "6", "--points", "150"});
    EXPECT_EQ(r.exit_code, 0) << r.err;
    EXPECT_EQ(r.err, "");
    EXPECT_TRUE(fs::exists(path)) << path;
    return path;
  }

  fs::path dir_;
};

std::string Describe(const CliResult& r) {
  return "exit " + std::to_string(r.exit_code) + "\n--- stdout:\n" + r.out + "\n--- stderr:\n" + r.err;
}

// ------------------------------------------------------------ happy paths

TEST_F(CliTest, HelpExitsZero) {
  const CliResult r = Run({"--help"});
  EXPECT_EQ(r.exit_code, 0) << Describe(r);
  EXPECT_TRUE(Contains(r.out, "bal")) << r.out;
  EXPECT_TRUE(Contains(r.out, "generate-bal")) << r.out;
}

TEST_F(CliTest, HelpListsTheSfmCommandsOfTheModule) {
  const CliResult r = Run({"--help"});
  EXPECT_EQ(r.exit_code, 0) << Describe(r);
  EXPECT_TRUE(Contains(r.out, "Incremental structure from motion")) << r.out;
  EXPECT_FALSE(Contains(r.out, "unavailable")) << r.out;
  const CliResult bench = Run({"bench", "--help"});
  EXPECT_TRUE(Contains(bench.out, "rise sfm and COLMAP")) << bench.out;
}

TEST_F(CliTest, CommandsWithoutImagesDoNotLoadOpenCv) {
  // OpenCV's readers pull in GDAL, GDCM and FFmpeg: 0.18 s before anything
  // runs. Only the sfm commands (and help, which lists them) load them.
  for (const std::vector<std::string>& args :
       {std::vector<std::string>{"posegraph", "--help"}, {"bal", "--help"}, {"bench", "bal", "--help"}}) {
    const CliResult r = Run(args, "LD_DEBUG=libs");
    EXPECT_EQ(r.exit_code, 0) << Describe(r);
    EXPECT_FALSE(Contains(r.err, "libopencv")) << args[0] << " loaded OpenCV";
  }
  const CliResult sfm = Run({"sfm", "--help"}, "LD_DEBUG=libs");
  EXPECT_EQ(sfm.exit_code, 0) << Describe(sfm);
  EXPECT_TRUE(Contains(sfm.err, "libopencv_imgcodecs")) << "LD_DEBUG=libs printed nothing: the check above proves nothing";
}

TEST_F(CliTest, VersionNamesRiseAndItsLibraries) {
  const CliResult r = Run({"--version"});
  EXPECT_EQ(r.exit_code, 0) << Describe(r);
  EXPECT_TRUE(StartsWith(r.out, "rise 0.")) << r.out;
  EXPECT_TRUE(Contains(r.out, "Eigen 3.")) << r.out;
  EXPECT_TRUE(Contains(r.out, "OpenCV 4.")) << r.out;
}

TEST_F(CliTest, GenerateBalIsDeterministicAndWritesTruth) {
  const fs::path a = dir_ / "a.bal";
  const fs::path b = dir_ / "b.bal";
  const fs::path truth = dir_ / "truth.bal";
  CliResult r = Run({"generate-bal", a.string(), "--cameras", "6", "--points", "150", "--seed", "7", "--truth",
                     truth.string()});
  ASSERT_EQ(r.exit_code, 0) << Describe(r);
  r = Run({"generate-bal", b.string(), "--cameras", "6", "--points", "150", "--seed", "7"});
  ASSERT_EQ(r.exit_code, 0) << Describe(r);
  EXPECT_EQ(ReadFile(a), ReadFile(b));

  Result<BalProblem> problem = ReadBal(a);
  ASSERT_TRUE(problem.ok()) << problem.status().message();
  EXPECT_EQ(problem->num_cameras(), 6);
  EXPECT_EQ(problem->num_points(), 150);
  EXPECT_GE(problem->num_observations(), 2 * 150);
  Result<BalProblem> t = ReadBal(truth);
  ASSERT_TRUE(t.ok()) << t.status().message();
  EXPECT_EQ(t->num_cameras(), 6);
  EXPECT_EQ(t->num_points(), 150);
  EXPECT_EQ(t->num_observations(), problem->num_observations());
}

TEST_F(CliTest, BalRefinesAndWritesOutputPlyAndReport) {
  const fs::path input = Generate();
  const fs::path output = dir_ / "refined.bal";
  const fs::path ply = dir_ / "refined.ply";
  const fs::path report = dir_ / "report.json";
  const CliResult r = Run({"bal", input.string(), "--threads", "1", "--output", output.string(), "--ply",
                           ply.string(), "--report", report.string()});
  ASSERT_EQ(r.exit_code, 0) << Describe(r);
  EXPECT_EQ(r.err, "");
  // Not quiet: the per-iteration table is printed.
  EXPECT_TRUE(Contains(r.out, "iter ")) << r.out;
  EXPECT_TRUE(Contains(r.out, "|gradient|")) << r.out;

  // --output: a BAL file with the same structure as the input.
  Result<BalProblem> in = ReadBal(input);
  ASSERT_TRUE(in.ok()) << in.status().message();
  Result<BalProblem> out = ReadBal(output);
  ASSERT_TRUE(out.ok()) << out.status().message();
  EXPECT_EQ(out->num_cameras(), in->num_cameras());
  EXPECT_EQ(out->num_points(), in->num_points());
  ASSERT_EQ(out->num_observations(), in->num_observations());
  for (int i = 0; i < in->num_observations(); ++i) {
    EXPECT_EQ(out->observations[i].camera, in->observations[i].camera);
    EXPECT_EQ(out->observations[i].point, in->observations[i].point);
    EXPECT_EQ(out->observations[i].x, in->observations[i].x);
    EXPECT_EQ(out->observations[i].y, in->observations[i].y);
  }
  EXPECT_NE(out->points, in->points) << "the estimate was not refined";

  // --ply: a binary little-endian PLY.
  const std::string ply_text = ReadFile(ply);
  EXPECT_TRUE(StartsWith(ply_text, "ply\n")) << ply_text.substr(0, 64);
  EXPECT_TRUE(Contains(ply_text.substr(0, 512), "format binary_little_endian 1.0")) << ply_text.substr(0, 200);
  EXPECT_TRUE(Contains(ply_text.substr(0, 512), "end_header\n"));

  // --report: JSON with the documented fields.
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(ReadFile(report));
  } catch (const nlohmann::json::exception& e) {
    FAIL() << report << " is not JSON: " << e.what();
  }
  for (const char* field : {"solver", "loss", "loss_scale", "num_cameras", "num_points", "num_observations",
                            "initial_cost", "final_cost", "iterations", "wall_time_s", "termination", "records"}) {
    EXPECT_TRUE(j.contains(field)) << "report lacks \"" << field << "\":\n" << j.dump(2);
  }
  ASSERT_TRUE(j["records"].is_array());
  ASSERT_FALSE(j["records"].empty());
  EXPECT_EQ(j["solver"], "dogleg");
  EXPECT_EQ(j["loss"], "pseudo-huber");
  EXPECT_EQ(j["loss_scale"].get<double>(), 1.0);
  EXPECT_EQ(j["num_cameras"].get<int>(), in->num_cameras());
  EXPECT_EQ(j["num_points"].get<int>(), in->num_points());
  EXPECT_EQ(j["num_observations"].get<int>(), in->num_observations());
  EXPECT_TRUE(j["termination"].is_string());
  EXPECT_NE(j["termination"], "failure");
  const double initial_cost = j["initial_cost"].get<double>();
  const double final_cost = j["final_cost"].get<double>();
  EXPECT_TRUE(std::isfinite(initial_cost));
  EXPECT_TRUE(std::isfinite(final_cost));
  EXPECT_GE(final_cost, 0.0);
  EXPECT_LE(final_cost, initial_cost);
  EXPECT_GE(j["iterations"].get<int>(), 1);
  EXPECT_GE(j["wall_time_s"].get<double>(), 0.0);
  EXPECT_EQ(static_cast<int>(j["records"].size()), j["iterations"].get<int>());
  for (const nlohmann::json& rec : j["records"]) {
    for (const char* field : {"iteration", "cost", "gradient_max_norm", "step_norm", "radius", "rho", "accepted",
                              "iteration_time_s"}) {
      EXPECT_TRUE(rec.contains(field)) << "record lacks \"" << field << "\": " << rec.dump();
    }
    EXPECT_TRUE(rec["accepted"].is_boolean());
    EXPECT_TRUE(rec["iteration"].is_number_integer());
  }
  EXPECT_EQ(j["records"].back()["cost"].get<double>(), final_cost);
}

class CliSolverTest : public CliTest, public ::testing::WithParamInterface<const char*> {};

TEST_P(CliSolverTest, RunsOnGeneratedFile) {
  const std::string solver = GetParam();
  const fs::path input = Generate();
  const fs::path report = dir_ / "report.json";
  const fs::path output = dir_ / "out.bal";
  const CliResult r = Run({"bal", input.string(), "--solver", solver, "--threads", "1", "--quiet", "--report",
                           report.string(), "--output", output.string()});
  ASSERT_EQ(r.exit_code, 0) << Describe(r);
  EXPECT_EQ(r.err, "");
  // --quiet: no iteration table (neither header nor rows), but the result line.
  EXPECT_FALSE(Contains(r.out, "|gradient|")) << r.out;
  for (const std::string& line : Lines(r.out)) EXPECT_FALSE(StartsWith(line, "   1  ")) << r.out;
  EXPECT_TRUE(Contains(r.out, " -> ")) << r.out;
  EXPECT_TRUE(Contains(r.out, " iterations (")) << r.out;
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(ReadFile(report));
  } catch (const nlohmann::json::exception& e) {
    FAIL() << report << " is not JSON: " << e.what();
  }
  EXPECT_EQ(j["solver"], solver);
  EXPECT_NE(j["termination"], "failure");
  EXPECT_LE(j["final_cost"].get<double>(), j["initial_cost"].get<double>());
  EXPECT_FALSE(j["records"].empty());
  EXPECT_TRUE(ReadBal(output).ok());
}

INSTANTIATE_TEST_SUITE_P(AllSolvers, CliSolverTest,
                         ::testing::Values("dogleg", "gn", "lm", "ceres-lm", "ceres-dogleg", "rise", "isam"),
                         [](const ::testing::TestParamInfo<const char*>& p) {
                           std::string name = p.param;
                           std::replace(name.begin(), name.end(), '-', '_');
                           return name;
                         });

TEST_F(CliTest, BalOptionsRun) {
  const fs::path input = Generate();
  for (const std::vector<std::string>& extra :
       {std::vector<std::string>{"--paper-preset", "--max-iterations", "20"},
        std::vector<std::string>{"--loss", "cauchy", "--loss-scale", "2"},
        std::vector<std::string>{"--loss", "none", "--linear-solver", "sparse-qr"},
        std::vector<std::string>{"--constant-cameras", "0,1", "--max-iterations", "3"}}) {
    std::vector<std::string> args = {"bal", input.string(), "--quiet", "--threads", "1"};
    args.insert(args.end(), extra.begin(), extra.end());
    std::string shown;
    for (const std::string& a : extra) shown += " " + a;
    SCOPED_TRACE("rise bal INPUT" + shown);
    const CliResult r = Run(args);
    EXPECT_EQ(r.exit_code, 0) << Describe(r);
    EXPECT_EQ(r.err, "");
  }
}

// -------------------------------------------------------------- bad input

struct BadInput {
  const char* name;
  // Line the message must cite ("path:line:"); 0 = no line (file-level error).
  int line;
};

class CliBadInputTest : public CliTest, public ::testing::WithParamInterface<BadInput> {
 protected:
  // Writes the bad file for GetParam() (nothing for "missing") and returns its path.
  fs::path MakeBadFile() {
    const std::string name = GetParam().name;
    const fs::path path = dir_ / (name + ".bal");
    if (name == "missing") return path;
    if (name == "empty") {
      WriteFile(path, "");
      return path;
    }
    if (name == "garbage") {
      WriteFile(path, std::string("hello, world\x01\x02\xff not a BAL file\n"));
      return path;
    }
    const fs::path good = Generate("good.bal");
    std::vector<std::string> lines = Lines(ReadFile(good));
    fs::remove(good);
    // Header "6 150 N"; lines 2..N+1 observations "camera point x y"; then
    // one parameter per line: 9 per camera, then 3 per point.
    EXPECT_GT(lines.size(), 100u);
    if (name == "truncated") {
      lines.resize(100);  // Ends inside the observations.
      lines.back() = lines.back().substr(0, lines.back().find(' ') + 1);  // ... and mid-line.
    } else if (name == "camera_index") {
      lines[1] = "6" + lines[1].substr(lines[1].find(' '));  // Line 2: camera 6 of 6.
    } else if (name == "nan") {
      std::istringstream header(lines[0]);
      int cameras = 0, points = 0, observations = 0;
      header >> cameras >> points >> observations;
      nan_line_ = observations + 1 + 4;  // Camera 0, parameter 3 (translation x).
      lines[nan_line_ - 1] = "nan";
    } else {
      ADD_FAILURE() << "unknown case " << name;
    }
    std::string text;
    for (const std::string& l : lines) text += l + "\n";
    if (name == "truncated") text.pop_back();  // No final newline either.
    WriteFile(path, text);
    return path;
  }

  int ExpectedLine() const { return std::string(GetParam().name) == "nan" ? nan_line_ : GetParam().line; }

  int nan_line_ = 0;
};

TEST_P(CliBadInputTest, ExitsOneWithOneLineAndWritesNothing) {
  const fs::path bad = MakeBadFile();
  const fs::path out_bal = dir_ / "OUT.bal";
  const fs::path out_ply = dir_ / "OUT.ply";
  const fs::path out_json = dir_ / "OUT.json";
  const std::vector<std::string> args = {"bal",   bad.string(), "--output", out_bal.string(), "--ply",
                                         out_ply.string(), "--report", out_json.string()};
  for (const bool preexisting : {false, true}) {
    SCOPED_TRACE(preexisting ? "OUT.bal existed before" : "no OUT.bal before");
    const std::string sentinel = "precious user data, must survive\n";
    if (preexisting) WriteFile(out_bal, sentinel);
    const std::set<std::string> before = ListDir(dir_);

    const CliResult r = Run(args);
    EXPECT_EQ(r.exit_code, 1) << Describe(r);
    const std::vector<std::string> err_lines = Lines(r.err);
    ASSERT_EQ(err_lines.size(), 1u) << Describe(r);
    EXPECT_EQ(r.err.back(), '\n');
    const std::string& line = err_lines[0];
    EXPECT_TRUE(StartsWith(line, "rise bal: error: ")) << line;
    EXPECT_TRUE(Contains(line, bad.string())) << line;
    if (ExpectedLine() > 0) {
      EXPECT_TRUE(Contains(line, bad.string() + ":" + std::to_string(ExpectedLine()) + ":"))
          << "expected line " << ExpectedLine() << " in: " << line;
    } else if (std::string(GetParam().name) == "truncated") {
      // Some line of the file, whichever the reader reports.
      const std::string prefix = bad.string() + ":";
      const size_t at = line.find(prefix);
      ASSERT_NE(at, std::string::npos) << line;
      EXPECT_TRUE(std::isdigit(static_cast<unsigned char>(line[at + prefix.size()]))) << line;
    }
    EXPECT_FALSE(fs::exists(out_ply));
    EXPECT_FALSE(fs::exists(out_json));
    if (preexisting) {
      EXPECT_TRUE(ReadFile(out_bal) == sentinel) << out_bal << " was overwritten";
    } else {
      EXPECT_FALSE(fs::exists(out_bal));
    }
    // No temporary files left behind either.
    EXPECT_EQ(ListDir(dir_), before);
  }
}

INSTANTIATE_TEST_SUITE_P(Cases, CliBadInputTest,
                         ::testing::Values(BadInput{"empty", 0}, BadInput{"garbage", 1}, BadInput{"truncated", 0},
                                           BadInput{"camera_index", 2}, BadInput{"nan", 0},
                                           BadInput{"missing", 0}),
                         [](const ::testing::TestParamInfo<BadInput>& p) { return std::string(p.param.name); });

// ----------------------------------------------------------- usage errors

TEST_F(CliTest, UsageErrorsExitTwoAndWriteNothing) {
  const fs::path input = Generate();
  const fs::path out_bal = dir_ / "OUT.bal";
  const std::vector<std::vector<std::string>> cases = {
      {"bal", input.string(), "--solver", "newton"},
      {"bal", input.string(), "--loss-scale", "-1"},
      {"bal", input.string(), "--loss-scale=-1"},
      {"bal", input.string(), "--loss-scale", "0"},
      {"bench", "bal", input.string(), "--loss-scale", "0"},
      {"bal", input.string(), "--threads", "0"},
      {"bal", input.string(), "--solver", "rise", "--local-cameras", "-1"},
      {"bal", input.string(), "--solver", "rise", "--local-cameras", "two"},
      {"bal", input.string(), "--solver", "rise", "--global-step-every", "0"},
      {"bal", input.string(), "--loss", "l2"},
      {"bal", input.string(), "--linear-solver", "dense"},
      {"bal", input.string(), "--covariance", (dir_ / "c.json").string(), "--covariance-gauge", "fixed"},
      {"bal", input.string(), "--no-such-flag"},
      {"bal"},
      {"bal", "--output", out_bal.string()},
      {},
      {"no-such-command"},
  };
  for (std::vector<std::string> args : cases) {
    std::string shown;
    for (const std::string& a : args) shown += " " + a;
    SCOPED_TRACE("rise" + shown);
    if (args.size() > 1 && args[0] == "bal" && args[1] == input.string()) {
      args.insert(args.end(), {"--output", out_bal.string()});
    }
    const CliResult r = Run(args);
    EXPECT_EQ(r.exit_code, 2) << Describe(r);
    EXPECT_NE(r.err, "") << "a usage error must say what is wrong";
    EXPECT_FALSE(fs::exists(out_bal));
  }
}

// Invalid generator options are a usage error, never a RISE_CHECK abort.
TEST_F(CliTest, GenerateBalRejectsInvalidOptions) {
  const fs::path out = dir_ / "x.bal";
  for (const std::vector<std::string>& args :
       {std::vector<std::string>{"generate-bal", out.string(), "--cameras", "1"},
        std::vector<std::string>{"generate-bal", out.string(), "--points", "0"},
        std::vector<std::string>{"generate-bal", out.string(), "--outliers", "2"}}) {
    const CliResult r = Run(args);
    EXPECT_EQ(r.exit_code, 2) << Describe(r);
    EXPECT_EQ(Lines(r.err).size(), 1u) << Describe(r);
    EXPECT_TRUE(StartsWith(r.err, "rise generate-bal: error: ")) << r.err;
    EXPECT_FALSE(fs::exists(out));
  }
}

// All outputs are published together: when the last one cannot be written,
// none is, and the user's existing file survives.
TEST_F(CliTest, BalWritesNoOutputWhenALaterOutputFails) {
  const fs::path input = Generate();
  const fs::path out_bal = dir_ / "OUT.bal";
  const fs::path out_ply = dir_ / "OUT.ply";
  const std::string sentinel = "precious user data, must survive\n";
  WriteFile(out_bal, sentinel);
  const CliResult r = Run({"bal", input.string(), "--quiet", "--output", out_bal.string(), "--ply",
                           out_ply.string(), "--report", (dir_ / "no_such_dir" / "OUT.json").string()});
  EXPECT_EQ(r.exit_code, 1) << Describe(r);
  EXPECT_EQ(Lines(r.err).size(), 1u) << Describe(r);
  EXPECT_TRUE(ReadFile(out_bal) == sentinel) << out_bal << " was overwritten";
  EXPECT_FALSE(fs::exists(out_ply));
}

// ------------------------------------------------------------------ plots

// Rows of a CSV file (no quoting: rise's CSVs have none), header first.
std::vector<std::vector<std::string>> Csv(const std::string& text) {
  std::vector<std::vector<std::string>> rows;
  for (const std::string& line : Lines(text)) {
    std::vector<std::string> cells;
    std::stringstream ss(line);
    std::string cell;
    while (std::getline(ss, cell, ',')) cells.push_back(cell);
    rows.push_back(cells);
  }
  return rows;
}

TEST_F(CliTest, BalAndPoseGraphPlotsWriteTheImageAndTheDataItShows) {
  const fs::path input = Generate();
  for (const char* solver : {"dogleg", "rise"}) {
    SCOPED_TRACE(solver);
    const fs::path plot = dir_ / (std::string(solver) + ".svg");
    const fs::path report = dir_ / (std::string(solver) + ".json");
    const CliResult r = Run({"bal", input.string(), "--solver", solver, "--quiet", "--threads", "1", "--plot",
                             plot.string(), "--report", report.string()});
    ASSERT_EQ(r.exit_code, 0) << Describe(r);
    EXPECT_TRUE(Contains(ReadFile(plot), "<svg")) << plot;
    const nlohmann::json j = nlohmann::json::parse(ReadFile(report));
    const std::vector<std::vector<std::string>> rows = Csv(ReadFile(dir_ / (std::string(solver) + ".csv")));
    const bool online = std::string(solver) == "rise";
    // Batch: one row per iteration record; online: one per camera update and final iteration.
    const nlohmann::json& expected = online ? j.at("online_steps") : j.at("records");
    ASSERT_EQ(rows.size(), 1u + expected.size());
    EXPECT_EQ(rows[0][1], online ? "camera" : "cost");
    for (size_t k = 1; k < rows.size(); ++k) {
      EXPECT_DOUBLE_EQ(std::stod(rows[k][online ? 2 : 1]), expected[k - 1].at("cost").get<double>()) << k;
    }
  }
  const fs::path instances = dir_ / "instances";
  ASSERT_EQ(Run({"spheres", "--instances", "1", "--steps", "8", "--slices", "6", "--methods", "dogleg",
                 "--write-instances", instances.string()})
                .exit_code,
            0);
  const fs::path plot = dir_ / "graph.png";
  const CliResult g = Run({"posegraph", (instances / "sphere_seed1.txt").string(), "--solver", "rise", "--quiet",
                           "--threads", "1", "--plot", plot.string()});
  ASSERT_EQ(g.exit_code, 0) << Describe(g);
  EXPECT_TRUE(StartsWith(ReadFile(plot), "\x89PNG")) << plot;
  const std::vector<std::vector<std::string>> rows = Csv(ReadFile(dir_ / "graph.csv"));
  ASSERT_EQ(rows.size(), 1u + 48u);  // one row per pose update.
  EXPECT_EQ(rows[0][1], "pose");
  EXPECT_EQ(rows.back()[1], "47");
  // A plot that is not .svg or .png is a usage error, before any work.
  const CliResult bad = Run({"posegraph", (instances / "sphere_seed1.txt").string(), "--plot",
                             (dir_ / "graph.pdf").string()});
  EXPECT_EQ(bad.exit_code, 2) << Describe(bad);
  EXPECT_FALSE(fs::exists(dir_ / "graph.pdf"));
}

// ------------------------------------------------------------- covariance

// Each block as the file has it (row-major nested arrays).
Eigen::MatrixXd BlockOf(const nlohmann::json& block) {
  const nlohmann::json& rows = block.at("covariance");
  Eigen::MatrixXd m(rows.size(), rows.size());
  for (size_t r = 0; r < rows.size(); ++r) {
    for (size_t c = 0; c < rows.size(); ++c) m(r, c) = rows[r][c].get<double>();
  }
  return m;
}

TEST_F(CliTest, BalWritesTheCovarianceOfEveryFreeVariableAtTheRefinedEstimate) {
  const fs::path input = Generate();
  const fs::path output = dir_ / "out.bal";
  const fs::path covariance = dir_ / "covariance.json";
  const fs::path report = dir_ / "report.json";
  const CliResult r = Run({"bal", input.string(), "--quiet", "--threads", "1", "--constant-cameras", "0,1",
                           "--output", output.string(), "--covariance", covariance.string(), "--report",
                           report.string()});
  ASSERT_EQ(r.exit_code, 0) << Describe(r);
  const nlohmann::json j = nlohmann::json::parse(ReadFile(covariance));
  EXPECT_EQ(j.at("gauge"), "constant variables");
  EXPECT_EQ(j.at("source"), "estimate");
  // The same blocks as the library computes at the written estimate, to the
  // last bit (the file round-trips doubles).
  Result<BalProblem> refined = ReadBal(output);
  ASSERT_TRUE(refined.ok()) << refined.status().message();
  Problem problem;
  const BalProblemIds ids = AddBalToProblem(*refined, RobustKernel{LossType::kPseudoHuber, 1.0}, &problem);
  problem.SetConstant(ids.cameras[0], true);
  problem.SetConstant(ids.cameras[1], true);
  Result<Covariance> expected = ComputeCovariance(problem, {});
  ASSERT_TRUE(expected.ok()) << expected.status().message();
  const nlohmann::json& blocks = j.at("blocks");
  ASSERT_EQ(blocks.size(), expected->variables.size());
  ASSERT_EQ(blocks.size(), static_cast<size_t>(refined->num_cameras() - 2 + refined->num_points()));
  EXPECT_EQ(blocks[0].at("role"), "camera");
  EXPECT_EQ(blocks[0].at("index"), 2);
  EXPECT_EQ(blocks.back().at("role"), "point");
  EXPECT_EQ(blocks.back().at("index"), refined->num_points() - 1);
  for (size_t i = 0; i < blocks.size(); ++i) {
    const Eigen::MatrixXd m = BlockOf(blocks[i]);
    EXPECT_EQ(m.rows(), problem.dim(expected->variables[i]));
    EXPECT_LE((m - expected->blocks[i]).norm(), 1e-12 * expected->blocks[i].norm()) << i;
  }
  const nlohmann::json rep = nlohmann::json::parse(ReadFile(report));
  EXPECT_EQ(rep.at("covariance").at("blocks"), blocks.size());
  EXPECT_EQ(rep.at("covariance").at("gauge"), "constant variables");
}

TEST_F(CliTest, CovarianceWithAFreeGaugeWritesNothingAndSaysHowToFixIt) {
  const fs::path input = Generate();
  const fs::path output = dir_ / "out.bal";
  const fs::path covariance = dir_ / "covariance.json";
  const CliResult r = Run({"bal", input.string(), "--quiet", "--threads", "1", "--output", output.string(),
                           "--covariance", covariance.string()});
  EXPECT_EQ(r.exit_code, 1) << Describe(r);
  EXPECT_EQ(Lines(r.err).size(), 1u) << Describe(r);
  EXPECT_TRUE(Contains(r.err, "two cameras")) << r.err;
  EXPECT_FALSE(fs::exists(output));
  EXPECT_FALSE(fs::exists(covariance));
  // The minimum-norm gauge needs no held camera.
  const CliResult m = Run({"bal", input.string(), "--quiet", "--threads", "1", "--covariance", covariance.string(),
                           "--covariance-gauge", "min-norm"});
  ASSERT_EQ(m.exit_code, 0) << Describe(m);
  EXPECT_EQ(nlohmann::json::parse(ReadFile(covariance)).at("gauge"), "minimum norm");
}

TEST_F(CliTest, PoseGraphWritesASixBySixCovariancePerFreePose) {
  const fs::path instances = dir_ / "instances";
  ASSERT_EQ(Run({"spheres", "--instances", "1", "--steps", "8", "--slices", "6", "--methods", "dogleg",
                 "--write-instances", instances.string()})
                .exit_code,
            0);
  for (const char* solver : {"dogleg", "rise"}) {
    SCOPED_TRACE(solver);
    const fs::path covariance = dir_ / (std::string(solver) + ".json");
    const CliResult r = Run({"posegraph", (instances / "sphere_seed1.txt").string(), "--solver", solver, "--quiet",
                             "--threads", "1", "--covariance", covariance.string()});
    ASSERT_EQ(r.exit_code, 0) << Describe(r);
    const nlohmann::json j = nlohmann::json::parse(ReadFile(covariance));
    const nlohmann::json& blocks = j.at("blocks");
    ASSERT_EQ(blocks.size(), 47u);  // pose 0 is held.
    for (size_t i = 0; i < blocks.size(); ++i) {
      EXPECT_EQ(blocks[i].at("role"), "pose");
      EXPECT_EQ(blocks[i].at("index"), static_cast<int>(i) + 1);
      const Eigen::MatrixXd m = BlockOf(blocks[i]);
      ASSERT_EQ(m.rows(), 6);
      EXPECT_LE((m - m.transpose()).norm(), 1e-15 * m.norm());
      EXPECT_GT(Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(m).eigenvalues().minCoeff(), 0.0);
    }
    // Uncertainty grows away from the held pose.
    EXPECT_GT(BlockOf(blocks.back()).trace(), BlockOf(blocks[0]).trace());
  }
}

// ------------------------------------------------------------------ bench

TEST_F(CliTest, BenchBalPrintsMarkdownTable) {
  const fs::path input = Generate();
  const CliResult r = Run({"bench", "bal", input.string(), "--solvers", "dogleg,ceres-lm", "--threads", "1"});
  ASSERT_EQ(r.exit_code, 0) << Describe(r);
  EXPECT_EQ(r.err, "");
  const std::vector<std::string> lines = Lines(r.out);
  std::vector<std::string> table;
  for (const std::string& l : lines) {
    if (StartsWith(l, "|")) table.push_back(l);
  }
  ASSERT_GE(table.size(), 2u) << r.out;
  EXPECT_TRUE(Contains(table[0], "time / ceres-lm")) << table[0];
  EXPECT_TRUE(StartsWith(table[1], "|---")) << table[1];
  ASSERT_EQ(table.size(), 4u) << "header, separator and one row per solver:\n" << r.out;
  const std::string name = input.filename().string();
  EXPECT_TRUE(StartsWith(table[2], "| " + name + " | dogleg |")) << table[2];
  EXPECT_TRUE(StartsWith(table[3], "| " + name + " | ceres-lm |")) << table[3];
  // ceres-lm is its own reference.
  EXPECT_TRUE(Contains(table[3], "| 1.00 |")) << table[3];
  const auto columns = [](const std::string& row) { return std::count(row.begin(), row.end(), '|'); };
  for (const std::string& row : table) EXPECT_EQ(columns(row), columns(table[0])) << row;
}


// ---------------------------------------------------------------- spheres

// `rise spheres` on tiny instances (10 poses per turn, 10 turns), 2 unless
// `extra` says --instances.
std::vector<std::string> SmallSpheres(std::vector<std::string> extra) {
  std::vector<std::string> args = {"spheres", "--steps", "10", "--slices", "10", "--threads", "1"};
  if (std::find(extra.begin(), extra.end(), "--instances") == extra.end()) args.insert(args.end(), {"--instances", "2"});
  args.insert(args.end(), extra.begin(), extra.end());
  return args;
}

TEST_F(CliTest, SpheresWritesReportCsvAndMarkdownWithTheTables) {
  const fs::path report = dir_ / "spheres.json";
  const fs::path csv = dir_ / "spheres.csv";
  const fs::path markdown = dir_ / "spheres.md";
  const CliResult r =
      Run(SmallSpheres({"--report", report.string(), "--csv", csv.string(), "--markdown", markdown.string()}));
  ASSERT_EQ(r.exit_code, 0) << Describe(r);
  EXPECT_TRUE(Contains(r.out, "Table I: batch methods")) << r.out;
  EXPECT_TRUE(Contains(r.out, "Table II: incremental methods")) << r.out;
  EXPECT_TRUE(Contains(r.out, "| Powell's Dog-Leg | mean |")) << r.out;
  EXPECT_TRUE(Contains(r.out, "586 of 1000 (58.6%)")) << "the paper's iSAM failures beside ours:\n" << r.out;
  EXPECT_EQ(ReadFile(markdown), r.out);
  // One progress line per instance on stderr (after the settings line).
  const std::vector<std::string> err = Lines(r.err);
  ASSERT_EQ(err.size(), 3u) << r.err;
  EXPECT_TRUE(StartsWith(err[1], "[1/2] seed 1:")) << err[1];
  EXPECT_TRUE(StartsWith(err[2], "[2/2] seed 2:")) << err[2];

  const nlohmann::json j = nlohmann::json::parse(ReadFile(report));
  EXPECT_EQ(j.at("instances"), 2);
  EXPECT_EQ(j.at("seed"), 1);
  EXPECT_EQ(j.at("settings").at("num_poses"), 100);
  EXPECT_EQ(j.at("settings").at("num_edges"), 99 + 90);
  EXPECT_EQ(j.at("settings").at("loss_scale"), 0.5);
  const nlohmann::json& methods = j.at("methods");
  EXPECT_EQ(methods.size(), 5u);
  for (const char* key : {"dogleg", "gn", "lm", "rise", "isam"}) {
    SCOPED_TRACE(key);
    ASSERT_TRUE(methods.contains(key));
    const nlohmann::json& m = methods.at(key);
    for (const char* field : {"objective", "time_s", "iterations"}) {
      for (const char* stat : {"mean", "median", "std"}) {
        ASSERT_TRUE(m.at(field).contains(stat)) << field << "." << stat;
      }
    }
    ASSERT_TRUE(m.at("interrupts").is_number_integer());
    ASSERT_TRUE(m.at("failures").is_number_integer());
    EXPECT_GE(m.at("failures").get<int>(), 0);
    EXPECT_LE(m.at("failures").get<int>() + m.at("interrupts").get<int>(), 2);
    ASSERT_EQ(m.at("per_instance").size(), 2u);
    int failures = 0;
    for (const nlohmann::json& row : m.at("per_instance")) {
      EXPECT_TRUE(row.at("failed").is_boolean());
      EXPECT_TRUE(row.at("interrupted").is_boolean());
      failures += row.at("failed").get<bool>();
    }
    EXPECT_EQ(failures, m.at("failures").get<int>());
    if (failures == 0) {
      EXPECT_GT(m.at("objective").at("mean").get<double>(), 0.0);
      EXPECT_GT(m.at("objective").at("median").get<double>(), 0.0);
    }
    // Incremental runs count one iteration per pose.
    if (std::string(key) == "rise") {
      EXPECT_EQ(m.at("per_instance")[0].at("iterations"), 100);
    }
  }
  // The batch methods agree on this easy problem (the optimum is unique).
  const double dogleg = methods.at("dogleg").at("objective").at("median");
  EXPECT_NEAR(methods.at("lm").at("objective").at("median").get<double>(), dogleg, 1e-3 * dogleg);

  // CSV: a header, then one row per (instance, method).
  const std::vector<std::string> rows = Lines(ReadFile(csv));
  ASSERT_EQ(rows.size(), 1u + 2u * 5u) << ReadFile(csv);
  EXPECT_TRUE(StartsWith(rows[0], "instance,seed,method,objective,")) << rows[0];
  EXPECT_TRUE(StartsWith(rows[1], "0,1,dogleg,")) << rows[1];
  EXPECT_TRUE(StartsWith(rows[10], "1,2,isam,")) << rows[10];
}

TEST_F(CliTest, SpheresIsDeterministicPerSeed) {
  const fs::path a = dir_ / "a.csv";
  const fs::path b = dir_ / "b.csv";
  ASSERT_EQ(Run(SmallSpheres({"--methods", "dogleg,rise", "--seed", "5", "--csv", a.string()})).exit_code, 0);
  ASSERT_EQ(Run(SmallSpheres({"--methods", "dogleg,rise", "--seed", "5", "--csv", b.string()})).exit_code, 0);
  // Equal but for the time_s column (the 7th).
  const auto without_time = [](const std::string& text) {
    std::vector<std::string> out;
    for (const std::string& line : Lines(text)) {
      std::vector<std::string> fields;
      std::istringstream in(line);
      for (std::string f; std::getline(in, f, ',');) fields.push_back(f);
      if (fields.size() > 6) fields.erase(fields.begin() + 6);
      std::string joined;
      for (const std::string& f : fields) joined += f + ",";
      out.push_back(joined);
    }
    return out;
  };
  const std::vector<std::string> rows = without_time(ReadFile(a));
  EXPECT_EQ(rows.size(), 1u + 2u * 2u);
  EXPECT_EQ(rows, without_time(ReadFile(b)));
}

TEST_F(CliTest, SpheresUsageErrorsExitTwoAndWriteNothing) {
  const fs::path report = dir_ / "r.json";
  const std::vector<std::vector<std::string>> cases = {
      {"--methods", "dogleg,newton"}, {"--methods", "dogleg,dogleg"}, {"--steps", "0"},
      {"--instances", "0"},           {"--loss-scale", "-1"},         {"--loss", "l2"},
      {"--robustification", "both"},  {"--plot", (dir_ / "x.pdf").string()}, {"--threads", "0"},
      {"--parametrization", "quaternion"},
  };
  for (const std::vector<std::string>& extra : cases) {
    std::string shown;
    for (const std::string& a : extra) shown += " " + a;
    SCOPED_TRACE("rise spheres" + shown);
    std::vector<std::string> args = SmallSpheres(extra);
    args.insert(args.end(), {"--report", report.string()});
    const CliResult r = Run(args);
    EXPECT_EQ(r.exit_code, 2) << Describe(r);
    EXPECT_NE(r.err, "");
    EXPECT_FALSE(fs::exists(report));
  }
}

// --parametrization euler runs RISE and iSAM on iSAM 1.6's (x, y, z, yaw,
// pitch, roll) poses and says so in the report.
TEST_F(CliTest, SpheresRunsTheIncrementalMethodsOnEulerPoses) {
  const fs::path report = dir_ / "spheres.json";
  const CliResult r = Run(SmallSpheres(
      {"--instances", "1", "--methods", "rise,isam", "--parametrization", "euler", "--report", report.string()}));
  ASSERT_EQ(r.exit_code, 0) << Describe(r);
  EXPECT_TRUE(Contains(r.err, "incremental parametrization euler")) << r.err;
  const nlohmann::json j = nlohmann::json::parse(ReadFile(report));
  EXPECT_EQ(j.at("settings").at("incremental_parametrization"), "euler");
  // RISE improves on the initial estimate; iSAM (undamped Gauss-Newton) may
  // diverge or stop early on a rank-deficient Jacobian: that is the point.
  const nlohmann::json& rise = j.at("methods").at("rise").at("per_instance").at(0);
  ASSERT_FALSE(rise.at("failed").get<bool>()) << rise;
  EXPECT_LT(rise.at("objective").get<double>(), rise.at("initial_objective").get<double>()) << rise;
  const nlohmann::json& isam = j.at("methods").at("isam").at("per_instance").at(0);
  EXPECT_TRUE(isam.at("failed").get<bool>() || isam.at("objective").is_number()) << isam;
}

// A report that cannot be written: exit 1, and the CSV that could have been
// is not published either (all outputs or none).
TEST_F(CliTest, SpheresWritesNothingWhenAnOutputFails) {
  const fs::path csv = dir_ / "ok.csv";
  const CliResult r = Run(SmallSpheres({"--instances", "1", "--methods", "dogleg", "--csv", csv.string(), "--report",
                                        (dir_ / "no_such_dir" / "r.json").string()}));
  EXPECT_EQ(r.exit_code, 1) << Describe(r);
  EXPECT_TRUE(Contains(r.err, "rise spheres: error: ")) << r.err;
  EXPECT_FALSE(fs::exists(csv));
  EXPECT_EQ(ListDir(dir_).size(), 0u) << "no temporaries left behind";
}

// --plot needs python3 with matplotlib: either a plot is written, or the
// command says what is missing, exits 1 and writes nothing.
TEST_F(CliTest, SpheresPlotIsWrittenOrClearlyRefused) {
  const fs::path plot = dir_ / "spheres.svg";
  const fs::path csv = dir_ / "spheres.csv";
  const CliResult r =
      Run(SmallSpheres({"--instances", "1", "--methods", "dogleg,rise", "--plot", plot.string(), "--csv", csv.string()}));
  if (r.exit_code == 0) {
    EXPECT_TRUE(Contains(ReadFile(plot), "<svg")) << plot;
    EXPECT_TRUE(fs::exists(csv));
  } else {
    EXPECT_EQ(r.exit_code, 1) << Describe(r);
    EXPECT_TRUE(Contains(r.err, "matplotlib") || Contains(r.err, "plot_spheres.py")) << r.err;
    EXPECT_FALSE(fs::exists(plot));
    EXPECT_FALSE(fs::exists(csv));
  }
}

// -------------------------------------------------------------- posegraph

TEST_F(CliTest, PoseGraphSolvesAGeneratedFileBatchAndIncremental) {
  const fs::path instances = dir_ / "instances";
  const CliResult g = Run({"spheres", "--instances", "1", "--steps", "8", "--slices", "6", "--methods", "dogleg",
                           "--write-instances", instances.string()});
  ASSERT_EQ(g.exit_code, 0) << Describe(g);
  const fs::path input = instances / "sphere_seed1.txt";
  ASSERT_TRUE(fs::exists(input));
  ASSERT_TRUE(fs::exists(instances / "sphere_seed1_groundtruth.txt"));
  for (const char* solver : {"dogleg", "gn", "lm", "rise", "isam"}) {
    SCOPED_TRACE(solver);
    const fs::path out = dir_ / (std::string(solver) + ".g2o");
    const fs::path report = dir_ / (std::string(solver) + ".json");
    const CliResult r = Run({"posegraph", input.string(), "--solver", solver, "--threads", "1", "--output",
                             out.string(), "--report", report.string()});
    ASSERT_EQ(r.exit_code, 0) << Describe(r);
    EXPECT_TRUE(Contains(r.out, "48 poses, 87 edges")) << r.out;
    EXPECT_TRUE(Contains(r.out, std::string(solver) + ": ")) << r.out;
    const nlohmann::json j = nlohmann::json::parse(ReadFile(report));
    EXPECT_EQ(j.at("num_poses"), 48);
    EXPECT_EQ(j.at("solver"), solver);
    EXPECT_LT(j.at("objective").get<double>(), j.at("initial_objective").get<double>());
    EXPECT_DOUBLE_EQ(j.at("cost").get<double>(), 0.5 * j.at("objective").get<double>());
    EXPECT_DOUBLE_EQ(j.at("initial_cost").get<double>(), 0.5 * j.at("initial_objective").get<double>());
    if (j.at("solver") == "rise" || j.at("solver") == "isam") {
      // 48 updates, every 100th relinearizes: one window, the first update
      // (a full solve) apart from the 47 Givens updates.
      const nlohmann::json& t = j.at("update_timing");
      ASSERT_EQ(t.at("windows").size(), 1u);
      const nlohmann::json& w = t.at("windows")[0];
      EXPECT_EQ(w.at("first_update"), 1);
      EXPECT_EQ(w.at("last_update"), 48);
      EXPECT_EQ(w.at("updates").get<int>() + w.at("relinearizations").get<int>(), 48);
      EXPECT_GT(w.at("mean_rows_rotated").get<double>(), 0.0);
      EXPECT_GT(w.at("mean_rows_solved").get<double>(), 0.0);
      EXPECT_GT(w.at("mean_factors_evaluated").get<double>(), 0.0);
      EXPECT_LE(w.at("median_s").get<double>(), w.at("p95_s").get<double>());
      EXPECT_LE(w.at("p95_s").get<double>(), w.at("max_s").get<double>());
    }
    // The output is a g2o graph with the same edges: solving it again with
    // dog-leg starts (and stays) at the optimum the batch methods found.
    const std::string text = ReadFile(out);
    EXPECT_TRUE(StartsWith(text, "VERTEX_SE3:QUAT 0 ")) << text.substr(0, 80);
    EXPECT_EQ(std::count(text.begin(), text.end(), '\n'), 48 + 87);
  }
  const nlohmann::json dogleg = nlohmann::json::parse(ReadFile(dir_ / "dogleg.json"));
  const fs::path again = dir_ / "again.json";
  ASSERT_EQ(Run({"posegraph", (dir_ / "dogleg.g2o").string(), "--quiet", "--report", again.string()}).exit_code, 0);
  const nlohmann::json j = nlohmann::json::parse(ReadFile(again));
  EXPECT_NEAR(j.at("initial_objective").get<double>(), dogleg.at("objective").get<double>(),
              1e-6 * dogleg.at("objective").get<double>());
}

// Two parts that no edge joins: each gets its own gauge (its first pose held
// constant), both are solved, and a warning names the parts. Both fit their
// edges exactly, which the online solvers now report as converged (they said
// no_convergence at S = 0 before).
TEST_F(CliTest, PoseGraphInTwoPartsSolvesEachAndNamesThem) {
  const fs::path input = dir_ / "two_parts.txt";
  WriteFile(input,
            "VERTEX3 0 0 0 0 0 0 0\nVERTEX3 1 1.2 0 0 0 0 0\nVERTEX3 2 10 0 0 0 0 0\nVERTEX3 3 10.5 0.3 0 0 0 0.1\n"
            "EDGE3 0 1 1 0 0 0 0 0\nEDGE3 2 3 1 0 0 0 0 0\n");
  for (const char* solver : {"dogleg", "rise", "isam"}) {
    SCOPED_TRACE(solver);
    const fs::path report = dir_ / (std::string(solver) + ".json");
    const CliResult r = Run({"posegraph", input.string(), "--solver", solver, "--quiet", "--report", report.string()});
    ASSERT_EQ(r.exit_code, 0) << Describe(r);
    EXPECT_TRUE(Contains(r.out, "warning: " + input.string() + ": the graph falls into 2 parts: poses 0-1 (2 poses), "
                                "poses 2-3 (2)"))
        << r.out;
    const nlohmann::json j = nlohmann::json::parse(ReadFile(report));
    EXPECT_EQ(j.at("num_components"), 2);
    EXPECT_LT(j.at("objective").get<double>(), 1e-12) << "both parts fit their one edge exactly";
    EXPECT_EQ(j.at("termination"), "converged") << j.at("message");
    EXPECT_TRUE(Contains(j.at("warnings").dump(), "2 parts")) << j.at("warnings").dump();
  }
}

TEST_F(CliTest, PoseGraphRejectsATruncatedFileNamingTheLine) {
  const fs::path instances = dir_ / "instances";
  ASSERT_EQ(Run({"spheres", "--instances", "1", "--steps", "5", "--slices", "4", "--methods", "dogleg",
                 "--write-instances", instances.string()})
                .exit_code,
            0);
  std::string text = ReadFile(instances / "sphere_seed1.txt");
  // Cut the file in the middle of its 30th line (an EDGE3 line).
  size_t pos = 0;
  for (int line = 1; line < 30; ++line) pos = text.find('\n', pos) + 1;
  const fs::path truncated = dir_ / "truncated.txt";
  WriteFile(truncated, text.substr(0, pos + 40));
  const fs::path out = dir_ / "out.g2o";
  const fs::path report = dir_ / "out.json";
  for (const char* solver : {"dogleg", "rise"}) {
    const CliResult r =
        Run({"posegraph", truncated.string(), "--solver", solver, "--output", out.string(), "--report", report.string()});
    EXPECT_EQ(r.exit_code, 1) << Describe(r);
    EXPECT_EQ(Lines(r.err).size(), 1u) << r.err;
    EXPECT_TRUE(StartsWith(r.err, "rise posegraph: error: " + truncated.string() + ":30: ")) << r.err;
    EXPECT_FALSE(fs::exists(out));
    EXPECT_FALSE(fs::exists(report));
  }
}

TEST_F(CliTest, PoseGraphUsageErrorsExitTwo) {
  const fs::path missing = dir_ / "missing.txt";
  const std::vector<std::vector<std::string>> cases = {
      {"posegraph", missing.string(), "--solver", "newton"},
      {"posegraph", missing.string(), "--loss", "pseudo-huber", "--loss-scale", "0"},
      {"posegraph", missing.string(), "--information", "both"},
      {"posegraph"},
  };
  for (const std::vector<std::string>& args : cases) {
    const CliResult r = Run(args);
    EXPECT_EQ(r.exit_code, 2) << Describe(r);
    EXPECT_NE(r.err, "");
  }
  const CliResult r = Run({"posegraph", missing.string()});
  EXPECT_EQ(r.exit_code, 1) << Describe(r);
  EXPECT_TRUE(StartsWith(r.err, "rise posegraph: error: " + missing.string())) << r.err;
}

// sphere2500.txt without a kernel: the published optimum is 0.5 chi2 = 7404.08
// (g2o / GTSAM error conventions); rise's first-order EDGE3 information reading
// lands 0.65 (1e-4 relative) below it, at 7403.43.
TEST_F(CliTest, PoseGraphSphere2500DogLegReachesTheKnownCost) {
  RISE_REQUIRE_DATASET(path, "posegraph/sphere2500.txt");
  const fs::path report = dir_ / "sphere2500.json";
  const CliResult r = Run({"posegraph", path.string(), "--quiet", "--threads", "1", "--report", report.string()});
  ASSERT_EQ(r.exit_code, 0) << Describe(r);
  const nlohmann::json j = nlohmann::json::parse(ReadFile(report));
  EXPECT_EQ(j.at("termination"), "converged");
  EXPECT_NEAR(j.at("cost").get<double>(), 7404.08, 1.0);
}

// ---------------------------------------------------------------- sfm

// A rendered 6-view sequence written as PNGs with its calibration.
fs::path WriteSequence(const fs::path& dir) {
  SyntheticSequenceOptions o;
  o.num_views = 6;
  o.arc_deg = 30.0;
  Result<SyntheticSequence> s = RenderSyntheticSequence(o);
  EXPECT_TRUE(s.ok()) << s.status().message();
  const fs::path seq = dir / "sequence";
  fs::create_directories(seq);
  const Status w = WriteSyntheticSequence(*s, seq);
  EXPECT_TRUE(w.ok()) << w.message();
  return seq;
}

TEST_F(CliTest, SfmReconstructsAFolderAndWritesEveryOutput) {
  const fs::path seq = WriteSequence(dir_);
  // A file that is not an image is reported and skipped, not fatal.
  WriteFile(seq / "view_003b.png", "not a png");
  const fs::path out = dir_ / "model", report = dir_ / "sfm.json", plot = dir_ / "sfm.png";
  const CliResult r = Run({"sfm", seq.string(), "--calib", (seq / "calibration.yaml").string(), "--max-features",
                           "1500", "--window", "3", "--output", out.string(), "--report", report.string(), "--plot",
                           plot.string()});
  ASSERT_EQ(r.exit_code, 0) << Describe(r);
  // One progress line per view on stderr, the skipped one with its reason.
  int view_lines = 0;
  for (const std::string& line : Lines(r.err)) view_lines += StartsWith(line, "view ") ? 1 : 0;
  EXPECT_EQ(view_lines, 7) << r.err;
  EXPECT_TRUE(Contains(r.err, "view_003b.png")) << r.err;
  EXPECT_TRUE(Contains(r.err, "skipped")) << r.err;
  EXPECT_EQ(ListDir(out), (std::set<std::string>{"cameras.txt", "images.txt", "points3D.txt", "model.bal",
                                                 "points.ply", "tracks.png", "report.json"}));
  const nlohmann::json j = nlohmann::json::parse(ReadFile(report));
  EXPECT_EQ(j.at("views"), 7);
  EXPECT_EQ(j.at("registered"), 6);
  EXPECT_EQ(j.at("unregistered"), nlohmann::json::array({"view_003b.png"}));
  EXPECT_GT(j.at("points").get<int>(), 300);
  EXPECT_GT(j.at("observations").get<int>(), 2 * j.at("points").get<int>() - 1);
  EXPECT_LT(j.at("reprojection_error_px").at("median").get<double>(), 1.0);
  EXPECT_LT(j.at("reprojection_error_px").at("mean").get<double>(), 1.0);
  EXPECT_GE(j.at("mean_track_length").get<double>(), 2.0);
  for (const char* stage : {"features", "matching", "registration", "update", "final", "total"}) {
    EXPECT_TRUE(j.at("time_s").contains(stage)) << stage;
  }
  EXPECT_EQ(j.at("per_view").size(), 7u);
  EXPECT_EQ(ReadFile(out / "report.json"), ReadFile(report));
  // The plot, and beside it the data it shows: a row per view as the report
  // has it (camera centres for the registered ones) and the points.
  EXPECT_TRUE(StartsWith(ReadFile(plot), "\x89PNG")) << plot;
  const std::vector<std::vector<std::string>> views = Csv(ReadFile(dir_ / "sfm.csv"));
  ASSERT_EQ(views.size(), 1u + 7u);
  EXPECT_EQ(views[0][0], "view");
  int registered = 0;
  for (size_t k = 1; k < views.size(); ++k) {
    const nlohmann::json& v = j.at("per_view")[k - 1];
    EXPECT_EQ(std::stoi(views[k][3]), v.at("points").get<int>()) << k;
    EXPECT_DOUBLE_EQ(std::stod(views[k][5]), v.at("rms_px").get<double>()) << k;
    registered += views[k][1] == "1";
    EXPECT_EQ(std::isfinite(std::stod(views[k][7])), views[k][1] == "1") << k;
  }
  EXPECT_EQ(registered, 6);
  EXPECT_EQ(Csv(ReadFile(dir_ / "sfm.points.csv")).size(), 1u + j.at("points").get<size_t>());
  // The COLMAP model reads back; its image names are the file names.
  Result<ColmapModel> colmap = ReadColmapText(out);
  ASSERT_TRUE(colmap.ok()) << colmap.status().message();
  EXPECT_EQ(colmap->images.size(), 6u);
  EXPECT_EQ(colmap->images.front().name, "view_000.png");
  EXPECT_EQ(colmap->points.size(), j.at("points").get<size_t>());
  // rise bal refines the BAL export.
  const CliResult b = Run({"bal", (out / "model.bal").string(), "--quiet"});
  EXPECT_EQ(b.exit_code, 0) << Describe(b);
}

TEST_F(CliTest, SfmBadInputIsAClearErrorAndWritesNothing) {
  const fs::path out = dir_ / "out";
  const CliResult missing = Run({"sfm", (dir_ / "nope").string(), "--output", out.string()});
  EXPECT_EQ(missing.exit_code, 1) << Describe(missing);
  EXPECT_TRUE(StartsWith(missing.err, "rise sfm: error: ")) << missing.err;
  EXPECT_TRUE(Contains(missing.err, "nope")) << missing.err;
  const fs::path empty = dir_ / "empty";
  fs::create_directories(empty);
  WriteFile(empty / "notes.txt", "no images here");
  const CliResult none = Run({"sfm", empty.string(), "--output", out.string()});
  EXPECT_EQ(none.exit_code, 1) << Describe(none);
  EXPECT_TRUE(Contains(none.err, "no images")) << none.err;
  // Unreadable images only: reported one by one, then no initial pair.
  WriteFile(empty / "a.jpg", "garbage");
  WriteFile(empty / "b.png", "");
  const CliResult junk = Run({"sfm", empty.string(), "--output", out.string()});
  EXPECT_EQ(junk.exit_code, 1) << Describe(junk);
  EXPECT_TRUE(Contains(junk.err, "a.jpg")) << junk.err;
  EXPECT_TRUE(Contains(junk.err, "no initial pair")) << junk.err;
  EXPECT_FALSE(fs::exists(out));
  // A calibration file that is not one.
  WriteFile(dir_ / "calib.yaml", "%YAML:1.0\nfoo: 1\n");
  const CliResult calib = Run({"sfm", empty.string(), "--calib", (dir_ / "calib.yaml").string()});
  EXPECT_EQ(calib.exit_code, 1) << Describe(calib);
  EXPECT_TRUE(Contains(calib.err, "calib.yaml")) << calib.err;
  // Usage errors exit 2.
  for (const std::vector<std::string>& args :
       std::vector<std::vector<std::string>>{{"sfm", empty.string(), "--features", "surf"},
                                             {"sfm", empty.string(), "--refine-intrinsics", "all"},
                                             {"sfm", empty.string(), "--loss-scale", "0"},
                                             {"sfm", empty.string(), "--min-angle", "90"},
                                             {"sfm", empty.string(), "--min-angle", "nan"},
                                             {"sfm", empty.string(), "--admit-max-error", "0"},
                                             {"sfm", empty.string(), "--admit-max-error", "nan"},
                                             {"sfm", empty.string(), "--admit-max-error", "inf"},
                                             {"sfm", empty.string(), "--admit-max-error", "-1"},
                                             {"sfm", empty.string(), "--local-cameras", "-3"},
                                             {"sfm", empty.string(), "--global-step-every", "0"},
                                             {"sfm"}}) {
    const CliResult u = Run(args);
    EXPECT_EQ(u.exit_code, 2) << Describe(u);
  }
  // A bad real names its option and what it expected, in one line.
  const CliResult scale = Run({"sfm", empty.string(), "--loss-scale", "-1"});
  EXPECT_TRUE(Contains(scale.err, "--loss-scale: expected a finite number > 0, got -1")) << scale.err;
  EXPECT_LT(scale.err.size(), 200u) << scale.err;
}

TEST_F(CliTest, SfmOutputThatIsAFileIsRefusedAndKept) {
  const fs::path seq = WriteSequence(dir_);
  const fs::path out = dir_ / "taken";
  WriteFile(out, "precious");
  const CliResult r = Run({"sfm", seq.string(), "--max-features", "500", "--window", "2", "--output", out.string()});
  EXPECT_EQ(r.exit_code, 1) << Describe(r);
  EXPECT_TRUE(Contains(r.err, "not a folder")) << r.err;
  EXPECT_EQ(ReadFile(out), "precious");
}

// Outputs are checked before any input is read or solved: an unwritable path
// costs nothing, names the option and the folder, and prints no progress.
TEST_F(CliTest, OutputsAreCheckedBeforeAnyWork) {
  const fs::path missing = dir_ / "no_such_dir";
  const fs::path input = Generate();
  const auto expect_refused = [&](const std::vector<std::string>& args, const std::string& option) {
    SCOPED_TRACE(args[0] + " " + option);
    const CliResult r = Run(args);
    EXPECT_EQ(r.exit_code, 1) << Describe(r);
    EXPECT_EQ(r.out, "") << "work was done before the check";
    ASSERT_EQ(Lines(r.err).size(), 1u) << Describe(r);
    EXPECT_TRUE(Contains(r.err, option + ": ")) << r.err;
    EXPECT_TRUE(Contains(r.err, "no_such_dir' does not exist")) << r.err;
  };
  // The input does not exist either: the output is what is reported, first.
  expect_refused({"bal", (dir_ / "absent.bal").string(), "--report", (missing / "r.json").string()}, "--report");
  expect_refused({"bal", input.string(), "--ply", (missing / "p.ply").string()}, "--ply");
  expect_refused({"posegraph", (dir_ / "absent.g2o").string(), "--output", (missing / "g.g2o").string()}, "--output");
  expect_refused(SmallSpheres({"--instances", "1", "--methods", "dogleg", "--csv", (missing / "c.csv").string()}),
                 "--csv");
  expect_refused({"sfm", (dir_ / "absent").string(), "--report", (missing / "r.json").string()}, "--report");
  // generate-bal writes both files or neither.
  const fs::path out = dir_ / "scene2.bal";
  expect_refused({"generate-bal", out.string(), "--truth", (missing / "t.bal").string()}, "--truth");
  EXPECT_FALSE(fs::exists(out));
  // A folder where a file is expected.
  const CliResult folder = Run({"bal", input.string(), "--output", dir_.string()});
  EXPECT_EQ(folder.exit_code, 1) << Describe(folder);
  EXPECT_TRUE(Contains(folder.err, "is a folder")) << folder.err;
}

// `rise sfm DIR --output DIR` would make the next run read its own tracks.png
// as a view: refused before any work; a subfolder of the images is fine.
TEST_F(CliTest, SfmOutputInTheImageFolderIsRefused) {
  const fs::path seq = WriteSequence(dir_);
  const std::set<std::string> before = ListDir(seq);
  const CliResult r = Run({"sfm", seq.string(), "--output", seq.string()});
  EXPECT_EQ(r.exit_code, 1) << Describe(r);
  EXPECT_TRUE(Contains(r.err, "is the image folder itself")) << r.err;
  EXPECT_EQ(ListDir(seq), before);
}

// A text file named .mp4: OpenCV's video backends printed their warnings and
// a GStreamer assertion before rise's error; now rise's line is the only one.
TEST_F(CliTest, SfmOnATextFileNamedMp4PrintsOneErrorLine) {
  const fs::path fake = dir_ / "clip.mp4";
  WriteFile(fake, "not a video\n");
  const CliResult r = Run({"sfm", fake.string()});
  EXPECT_EQ(r.exit_code, 1) << Describe(r);
  ASSERT_EQ(Lines(r.err).size(), 1u) << Describe(r);
  EXPECT_TRUE(StartsWith(r.err, "rise sfm: error: ")) << r.err;
  EXPECT_TRUE(Contains(r.err, "clip.mp4")) << r.err;
}

// Balbianello with a calibration of k1 = 1e4 registered every view and kept
// no point, and the command wrote the empty model and exited 0.
TEST_F(CliTest, SfmWithoutAPointIsAnErrorAndWritesNothing) {
  RISE_REQUIRE_DATASET(images, "images/balbianello");
  const fs::path calib = dir_ / "absurd.yaml";
  WriteFile(calib, "%YAML:1.0\ncamera_matrix: [ 700., 0., 320., 0., 700., 240., 0., 0., 1. ]\n"
                   "distortion_coefficients: [1e4, 0, 0, 0, 0]\n");
  const fs::path out = dir_ / "out";
  const CliResult r = Run({"sfm", images.string(), "--calib", calib.string(), "--quiet", "--output", out.string()});
  EXPECT_EQ(r.exit_code, 1) << Describe(r);
  EXPECT_TRUE(Contains(r.err, "no 3-D point in the reconstruction")) << r.err;
  EXPECT_TRUE(Contains(r.err, "absurd.yaml")) << r.err;
  EXPECT_FALSE(fs::exists(out));
}

TEST_F(CliTest, BenchSfmWithoutColmapSaysHowToGetIt) {
  const fs::path seq = dir_ / "seq";
  fs::create_directories(seq);
  const CliResult r = Run({"bench", "sfm", seq.string(), "--colmap", (dir_ / "no-colmap").string()});
  EXPECT_EQ(r.exit_code, 1) << Describe(r);
  EXPECT_TRUE(Contains(r.err, "not found")) << r.err;
  EXPECT_TRUE(Contains(r.err, "apt-get install colmap")) << r.err;
}

// Both tools side by side on the rendered sequence, where COLMAP is installed.
TEST_F(CliTest, BenchSfmRunsRiseAndColmapSideBySide) {
  if (std::system("colmap help > /dev/null 2>&1") != 0) GTEST_SKIP() << "COLMAP not installed (apt-get install colmap)";
  const fs::path seq = WriteSequence(dir_);
  const CliResult r = Run({"bench", "sfm", seq.string(), "--calib", seq.string() + "=" + (seq / "calibration.yaml").string(),
                           "--work-dir", dir_.string()});
  EXPECT_EQ(r.exit_code, 0) << Describe(r);
  EXPECT_TRUE(Contains(r.out, "| rise | 6 | 6 |")) << r.out;
  EXPECT_TRUE(Contains(r.out, "| colmap | 6 |")) << r.out;
  EXPECT_TRUE(Contains(r.out, "COLMAP / rise time")) << r.out;
}

}  // namespace
}  // namespace rise
