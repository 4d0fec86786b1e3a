// SPDX-License-Identifier: BSD-3-Clause
#include "rise/io/bal.h"

#include <bzlib.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <fstream>
#include <limits>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "rise/core/camera.h"
#include "rise/io/synthetic_bal.h"
#include "rise/model/bal_reprojection_factor.h"
#include "rise/model/problem.h"
#include "testing/datasets.h"

namespace rise {
namespace {

namespace fs = std::filesystem;

// A fresh folder under the system temp dir, removed with everything in it.
class BalTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = fs::temp_directory_path() /
           ("rise_bal_test_" + std::to_string(::getpid()) + "_" + info->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }

  fs::path WriteBytes(const std::string& name, const std::string& bytes) {
    const fs::path p = dir_ / name;
    std::ofstream out(p, std::ios::binary);
    out << bytes;
    return p;
  }

  // Reads `content` as a BAL file and expects a ParseError at `line` whose
  // message contains every one of `words`.
  void ExpectParseError(const std::string& content, int line, const std::vector<std::string>& words) {
    const fs::path p = WriteBytes("bad.txt", content);
    const Result<BalProblem> r = ReadBal(p);
    ASSERT_FALSE(r.ok()) << "accepted:\n" << content;
    EXPECT_EQ(r.status().code(), Status::Code::kParseError) << r.status().message();
    const std::string& m = r.status().message();
    const std::string prefix = p.string() + ":" + std::to_string(line) + ": ";
    EXPECT_EQ(m.rfind(prefix, 0), 0u) << "message '" << m << "' does not start with '" << prefix << "'";
    for (const std::string& w : words) EXPECT_NE(m.find(w), std::string::npos) << "'" << w << "' not in: " << m;
  }

  fs::path dir_;
};

std::string Bzip2(const std::string& text) {
  std::vector<char> out(text.size() + text.size() / 100 + 600 + 1024);
  unsigned int out_len = static_cast<unsigned int>(out.size());
  const int ret = BZ2_bzBuffToBuffCompress(out.data(), &out_len, const_cast<char*>(text.data()),
                                           static_cast<unsigned int>(text.size()), 9, 0, 0);
  EXPECT_EQ(ret, BZ_OK);
  return std::string(out.data(), out_len);
}

// A small valid file: 2 cameras, 3 points, 4 observations, with blank lines
// and runs of spaces like the real files.
std::string SmallFile() {
  std::string s = "2 3 4\n";
  s += "0 0     -3.859900e+02 3.871200e+02\n";
  s += "1 0 1.5 -2.5\n";
  s += "0 1 3 4\n";
  s += "1 2 5 6\n";
  for (int i = 0; i < 18; ++i) s += std::to_string(0.5 * i) + "\n";
  for (int i = 0; i < 9; ++i) s += std::to_string(-1.0 * i) + "\n";
  return s;
}

bool SameBal(const BalProblem& a, const BalProblem& b) {
  if (a.observations.size() != b.observations.size() || a.cameras != b.cameras || a.points != b.points) return false;
  for (size_t i = 0; i < a.observations.size(); ++i) {
    const BalObservation& p = a.observations[i];
    const BalObservation& q = b.observations[i];
    if (p.camera != q.camera || p.point != q.point || p.x != q.x || p.y != q.y) return false;
  }
  return true;
}

// Values that stress "%.16e" round-tripping: thirds, the tiny k2 of the -pre
// files, subnormals, the largest double, negative zero.
BalProblem AwkwardProblem() {
  std::mt19937_64 rng(7);
  auto random_double = [&rng]() {
    const double u = static_cast<double>(rng() >> 11) * 0x1.0p-53;
    return (u - 0.5) * std::pow(10.0, static_cast<double>(rng() % 40) - 20.0);
  };
  BalProblem bal;
  const int nc = 5, np = 40;
  for (int i = 0; i < 9 * nc; ++i) bal.cameras.push_back(random_double());
  for (int i = 0; i < 3 * np; ++i) bal.points.push_back(random_double());
  bal.cameras[0] = 1.0 / 3.0;
  bal.cameras[1] = 1e-19;
  bal.cameras[2] = std::numeric_limits<double>::denorm_min();
  bal.cameras[3] = std::numeric_limits<double>::max();
  bal.cameras[4] = -std::numeric_limits<double>::max();
  bal.cameras[5] = std::numeric_limits<double>::min();
  bal.points[0] = -0.0;
  for (int p = 0; p < np; ++p) {
    for (int c = 0; c < nc; c += 2) bal.observations.push_back({c, p, random_double(), random_double()});
  }
  return bal;
}

TEST_F(BalTest, WriteReadRoundTripIsExact) {
  const BalProblem bal = AwkwardProblem();
  const fs::path p = dir_ / "round_trip.txt";
  ASSERT_TRUE(WriteBal(bal, p).ok());
  const Result<BalProblem> back = ReadBal(p);
  ASSERT_TRUE(back.ok()) << back.status().message();
  EXPECT_TRUE(SameBal(bal, *back));
  EXPECT_TRUE(std::signbit(back->points[0]));  // -0 survives too.

  // Writing what was read gives the same bytes (the format is canonical).
  const fs::path p2 = dir_ / "round_trip2.txt";
  ASSERT_TRUE(WriteBal(*back, p2).ok());
  std::ifstream a(p, std::ios::binary), b(p2, std::ios::binary);
  std::stringstream sa, sb;
  sa << a.rdbuf();
  sb << b.rdbuf();
  EXPECT_EQ(sa.str(), sb.str());
  int files = 0;
  for ([[maybe_unused]] const auto& e : fs::directory_iterator(dir_)) ++files;
  EXPECT_EQ(files, 2) << "temporary files left behind";
}

TEST_F(BalTest, WriteBalLayout) {
  BalProblem bal;
  bal.cameras.assign(9, 0.25);
  bal.points = {1.0, 2.0, 3.0};
  bal.observations.push_back({0, 0, -385.99, 387.12});
  const fs::path p = dir_ / "layout.txt";
  ASSERT_TRUE(WriteBal(bal, p).ok());
  std::ifstream in(p);
  std::string line;
  std::vector<std::string> lines;
  while (std::getline(in, line)) lines.push_back(line);
  ASSERT_EQ(lines.size(), 1u + 1u + 9u + 3u);
  EXPECT_EQ(lines[0], "1 1 1");
  // Exactly printf's "%.16e" (17 significant digits: enough to round-trip).
  char expected[128];
  std::snprintf(expected, sizeof(expected), "0 0 %.16e %.16e", -385.99, 387.12);
  EXPECT_EQ(lines[1], expected);
  EXPECT_EQ(lines[1], "0 0 -3.8599000000000001e+02 3.8712000000000000e+02");
  EXPECT_EQ(lines[2], "2.5000000000000000e-01");
  EXPECT_EQ(lines[13], "3.0000000000000000e+00");
}

TEST_F(BalTest, WriteBalRefusesWhatReadBalWouldReject) {
  const fs::path p = dir_ / "never.txt";
  BalProblem bal;
  bal.cameras.assign(9, 0.0);
  bal.points.assign(3, 0.0);
  bal.observations.push_back({1, 0, 0.0, 0.0});
  Status s = WriteBal(bal, p);
  EXPECT_EQ(s.code(), Status::Code::kInvalidArgument);
  EXPECT_NE(s.message().find("observation 0"), std::string::npos) << s.message();
  bal.observations[0].camera = 0;
  bal.points[1] = std::numeric_limits<double>::quiet_NaN();
  s = WriteBal(bal, p);
  EXPECT_EQ(s.code(), Status::Code::kInvalidArgument);
  EXPECT_NE(s.message().find("point 0 coordinate 1"), std::string::npos) << s.message();
  EXPECT_FALSE(fs::exists(p));
}

TEST_F(BalTest, ReadsTokensNotLines) {
  // Blank lines, tabs, CRLF, runs of spaces and no final newline.
  std::string s = "\n\n 2\t3   4 \r\n\r\n";
  s += "0 0     -3.859900e+02 3.871200e+02\r\n1 0\n1.5\n-2.5 0 1 3 4 1 2 5 6\n\n";
  for (int i = 0; i < 18; ++i) s += std::to_string(0.5 * i) + (i % 9 == 8 ? "\n\n" : "\n");
  for (int i = 0; i < 9; ++i) s += std::to_string(-1.0 * i) + (i == 8 ? "" : " ");
  const Result<BalProblem> r = ReadBal(WriteBytes("quirky.txt", s));
  ASSERT_TRUE(r.ok()) << r.status().message();
  const Result<BalProblem> plain = ReadBal(WriteBytes("plain.txt", SmallFile()));
  ASSERT_TRUE(plain.ok()) << plain.status().message();
  EXPECT_TRUE(SameBal(*r, *plain));
  EXPECT_EQ(r->num_cameras(), 2);
  EXPECT_EQ(r->num_points(), 3);
  ASSERT_EQ(r->num_observations(), 4);
  EXPECT_EQ(r->observations[0].x, -385.99);
  EXPECT_EQ(r->observations[1].camera, 1);
  EXPECT_EQ(r->observations[1].y, -2.5);
  EXPECT_EQ(r->cameras[17], 8.5);
  EXPECT_EQ(r->points[8], -8.0);
}

TEST_F(BalTest, AcceptsEdgeCaseValues) {
  // Duplicate (camera, point) pairs are data, an underflowing value is a tiny
  // number, and a leading '+' is a sign.
  std::string s = "1 1 2\n0 0 1 2\n+0 0 1e-400 +3\n";
  for (int i = 0; i < 12; ++i) s += "1.25e-19 ";
  const Result<BalProblem> r = ReadBal(WriteBytes("edge.txt", s));
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_EQ(r->num_observations(), 2);
  EXPECT_EQ(r->observations[1].camera, 0);
  EXPECT_GE(r->observations[1].x, 0.0);
  EXPECT_LT(r->observations[1].x, 1e-300);
  EXPECT_EQ(r->observations[1].y, 3.0);
  EXPECT_EQ(r->points[2], 1.25e-19);

  const Result<BalProblem> empty_problem = ReadBal(WriteBytes("zero.txt", "0 0 0"));
  ASSERT_TRUE(empty_problem.ok()) << empty_problem.status().message();
  EXPECT_EQ(empty_problem->num_cameras(), 0);
}

TEST_F(BalTest, ReadsBzip2IncludingConcatenatedStreams) {
  const std::string text = SmallFile();
  const Result<BalProblem> plain = ReadBal(WriteBytes("plain.txt", text));
  ASSERT_TRUE(plain.ok());
  // The magic decides, not the name.
  const Result<BalProblem> bz = ReadBal(WriteBytes("compressed.txt", Bzip2(text)));
  ASSERT_TRUE(bz.ok()) << bz.status().message();
  EXPECT_TRUE(SameBal(*plain, *bz));
  // `cat a.bz2 b.bz2` decompresses to the concatenation.
  const size_t half = text.size() / 2;
  const Result<BalProblem> cat =
      ReadBal(WriteBytes("cat.txt.bz2", Bzip2(text.substr(0, half)) + Bzip2(text.substr(half))));
  ASSERT_TRUE(cat.ok()) << cat.status().message();
  EXPECT_TRUE(SameBal(*plain, *cat));
}

// ------------------------------------------------------------ parse errors

TEST_F(BalTest, EmptyFile) {
  for (const std::string content : {"", " \n\n\t\r\n"}) {
    const fs::path p = WriteBytes("empty.txt", content);
    const Result<BalProblem> r = ReadBal(p);
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.status().code(), Status::Code::kParseError);
    EXPECT_EQ(r.status().message(), p.string() + ": empty file");
  }
}

TEST_F(BalTest, GarbageHeader) {
  ExpectParseError("\n\nhello 1 1\n", 3, {"header", "number of cameras", "'hello'"});
  ExpectParseError("1 2.5 1\n", 1, {"header", "number of points", "'2.5'"});
}

TEST_F(BalTest, NegativeCount) {
  ExpectParseError("1 1 -4\n0 0 1 1\n", 1, {"header", "observations", "non-negative", "'-4'"});
}

TEST_F(BalTest, HugeCountFailsAtEndOfFileNotInTheAllocator) {
  ExpectParseError("2147483647 2147483647 2147483647\n0 0 1 1\n", 2,
                   {"unexpected end of file", "observation 1 of 2147483647"});
  ExpectParseError("1 1 99999999999\n", 1, {"header", "too large"});
}

TEST_F(BalTest, TruncatedHeader) {
  ExpectParseError("4\n7\n", 2, {"unexpected end of file", "header"});
}

TEST_F(BalTest, InconsistentHeader) {
  ExpectParseError("0 5 3\n", 1, {"header", "3 observations", "0 cameras"});
}

TEST_F(BalTest, TruncatedInObservations) {
  ExpectParseError("2 2 3\n0 0 1 2\n1 1 3 4\n0 1\n", 4,
                   {"unexpected end of file: expected 2 more values for observation 2 of 3"});
  ExpectParseError("2 2 3\n0 0 1 2\n1 1 3 4\n", 3,
                   {"unexpected end of file: expected 4 more values for observation 2 of 3"});
}

TEST_F(BalTest, TruncatedInCameras) {
  ExpectParseError("2 1 1\n0 0 1 2\n1 2 3 4 5 6 7 8 9\n1 2 3\n", 4,
                   {"unexpected end of file: expected 6 more values for camera 1 of 2"});
}

TEST_F(BalTest, TruncatedInPoints) {
  ExpectParseError("1 2 1\n0 0 1 2\n1 2 3 4 5 6 7 8 9\n1 2 3\n4", 5,
                   {"unexpected end of file: expected 2 more values for point 1 of 2"});
}

TEST_F(BalTest, CameraIndexOutOfRange) {
  ExpectParseError("2 2 2\n0 0 1 2\n\n5 1 3 4\n", 4,
                   {"observation 1: camera index 5, but the header declares 2 cameras"});
  ExpectParseError("2 2 2\n0 0 1 2\n-1 1 3 4\n", 3, {"observation 1: camera index -1"});
}

TEST_F(BalTest, PointIndexOutOfRange) {
  ExpectParseError("2 2 2\n0 2 1 2\n1 1 3 4\n", 2,
                   {"observation 0: point index 2, but the header declares 2 points"});
}

TEST_F(BalTest, NonIntegerIndex) {
  ExpectParseError("2 2 2\n0 0 1 2\n1.5 1 3 4\n", 3, {"observation 1", "integer camera index", "'1.5'"});
  ExpectParseError("2 2 2\n0 1e0 1 2\n", 2, {"observation 0", "integer point index", "'1e0'"});
}

TEST_F(BalTest, NonFiniteValues) {
  const std::string head = "1 1 1\n0 0 1 2\n";
  ExpectParseError(head + "0 0 0 0 0 0 0 nan 0\n1 2 3\n", 3,
                   {"expected a finite number for camera 0 parameter 7, found 'nan'"});
  ExpectParseError(head + "0 0 0 0 0 0 0 0 0\n1\n-inf\n3\n", 5,
                   {"expected a finite number for point 0 parameter 1, found '-inf'"});
  ExpectParseError("1 1 1\n0 0 1 INF\n", 2, {"observation 0 pixel y", "'INF'"});
  ExpectParseError(head + "0 0 0 0 0 0 1e400 0 0\n1 2 3\n", 3, {"camera 0 parameter 6", "'1e400'"});
}

TEST_F(BalTest, NonNumericToken) {
  ExpectParseError("1 1 1\n0 0 abc 2\n", 2, {"expected a finite number for observation 0 pixel x", "'abc'"});
  ExpectParseError("1 1 1\n0 0 1 2\n0 0 0 0 0 0 1.0x 0 0\n", 3, {"camera 0 parameter 6", "'1.0x'"});
  // Binary junk is shown tamed, not raw.
  ExpectParseError(std::string("1 1 1\n0 0 \x01\x02\xff 2\n"), 2, {std::string("'") + "???" + "'"});
}

TEST_F(BalTest, TrailingGarbage) {
  ExpectParseError(SmallFile() + "\n\n42\n", 35, {"trailing data", "'42'"});
  ExpectParseError(SmallFile() + "junk", 33, {"trailing data", "'junk'"});
}

TEST_F(BalTest, CorruptBzip2) {
  const fs::path p = WriteBytes("corrupt.txt.bz2", std::string("BZh9") + "this is not bzip2 data at all");
  Result<BalProblem> r = ReadBal(p);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), Status::Code::kParseError);
  EXPECT_EQ(r.status().message().rfind(p.string() + ": corrupt bzip2 data", 0), 0u) << r.status().message();

  const std::string good = Bzip2(SmallFile());
  const fs::path truncated = WriteBytes("truncated.bz2", good.substr(0, good.size() / 2));
  r = ReadBal(truncated);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find(truncated.string() + ": corrupt bzip2 data"), std::string::npos)
      << r.status().message();

  const fs::path trailing = WriteBytes("trailing.bz2", good + "xyz");
  r = ReadBal(trailing);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("corrupt bzip2 data"), std::string::npos) << r.status().message();
}

TEST_F(BalTest, MissingFile) {
  const fs::path p = dir_ / "does_not_exist.txt";
  const Result<BalProblem> r = ReadBal(p);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), Status::Code::kIoError);
  EXPECT_EQ(r.status().message(), p.string() + ": cannot open: No such file or directory");
}

TEST_F(BalTest, DirectoryIsAnIoError) {
  const Result<BalProblem> r = ReadBal(dir_);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), Status::Code::kIoError);
  EXPECT_NE(r.status().message().find(dir_.string() + ": cannot"), std::string::npos) << r.status().message();
}

// ---------------------------------------------------------- real datasets

struct DatasetCase {
  const char* relative;
  int cameras;
  int points;
  int observations;
};

// The counts from datasets/README.md's bal/ table.
const DatasetCase kDatasets[] = {
    {"bal/gtsam/dubrovnik-1-1-pre.txt", 1, 1, 1},
    {"bal/gtsam/dubrovnik-3-7-18-pre.txt", 3, 7, 18},
    {"bal/gtsam/dubrovnik-3-7-pre.txt", 3, 7, 19},
    {"bal/ladybug/bal-ladybug-problem-49-7776-pre-shrink-1800.txt", 49, 1800, 10863},
    {"bal/trafalgar/problem-21-11315-pre.txt.bz2", 21, 11315, 36455},
    {"bal/ladybug/problem-49-7776-pre.txt.bz2", 49, 7776, 31843},
    {"bal/ladybug/problem-73-11032-pre.txt", 73, 11032, 46122},
    {"bal/dubrovnik/problem-16-22106-pre.txt.bz2", 16, 22106, 83718},
};

class BalDatasetTest : public ::testing::TestWithParam<DatasetCase> {};

TEST_P(BalDatasetTest, CountsMatchTheReadme) {
  const DatasetCase& c = GetParam();
  RISE_REQUIRE_DATASET(path, c.relative);
  const Result<BalProblem> r = ReadBal(path);
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_EQ(r->num_cameras(), c.cameras);
  EXPECT_EQ(r->num_points(), c.points);
  EXPECT_EQ(r->num_observations(), c.observations);
  EXPECT_EQ(r->cameras.size(), 9u * c.cameras);
  EXPECT_EQ(r->points.size(), 3u * c.points);
  // Sorted by point, as the README says; a cheap check that fields did not shift.
  for (int i = 1; i < r->num_observations(); ++i) {
    ASSERT_LE(r->observations[i - 1].point, r->observations[i].point) << "observation " << i;
  }
  for (int i = 0; i < r->num_cameras(); ++i) EXPECT_GT(r->camera(i)[6], 100.0) << "camera " << i << " focal";
}

INSTANTIATE_TEST_SUITE_P(Readme,
                         BalDatasetTest,
                         ::testing::ValuesIn(kDatasets),
                         [](const ::testing::TestParamInfo<DatasetCase>& param_info) {
                           std::string name = fs::path(param_info.param.relative).filename().string();
                           for (char& ch : name) {
                             if (!std::isalnum(static_cast<unsigned char>(ch))) ch = '_';
                           }
                           return name;
                         });

TEST(BalDatasets, ShrinkFileIsLadybugRestrictedToTheFirst1800Points) {
  RISE_REQUIRE_DATASET(full_path, "bal/ladybug/problem-49-7776-pre.txt.bz2");
  RISE_REQUIRE_DATASET(shrink_path, "bal/ladybug/bal-ladybug-problem-49-7776-pre-shrink-1800.txt");
  const Result<BalProblem> full = ReadBal(full_path);
  const Result<BalProblem> shrink = ReadBal(shrink_path);
  ASSERT_TRUE(full.ok()) << full.status().message();
  ASSERT_TRUE(shrink.ok()) << shrink.status().message();
  EXPECT_EQ(shrink->cameras, full->cameras);
  EXPECT_TRUE(std::equal(shrink->points.begin(), shrink->points.end(), full->points.begin()));
  for (int i = 0; i < shrink->num_observations(); ++i) {
    const BalObservation& a = shrink->observations[i];
    const BalObservation& b = full->observations[i];
    ASSERT_TRUE(a.camera == b.camera && a.point == b.point && a.x == b.x && a.y == b.y) << "observation " << i;
  }
  EXPECT_GE(full->observations[shrink->num_observations()].point, 1800);
}

TEST(BalDatasets, Gtsam18IsGtsam19MinusOneObservation) {
  RISE_REQUIRE_DATASET(p19, "bal/gtsam/dubrovnik-3-7-pre.txt");
  RISE_REQUIRE_DATASET(p18, "bal/gtsam/dubrovnik-3-7-18-pre.txt");
  const Result<BalProblem> a = ReadBal(p19);
  const Result<BalProblem> b = ReadBal(p18);
  ASSERT_TRUE(a.ok() && b.ok());
  std::vector<BalObservation> expected;
  for (const BalObservation& o : a->observations) {
    if (!(o.camera == 0 && o.point == 6)) expected.push_back(o);
  }
  ASSERT_EQ(expected.size(), b->observations.size());
  for (size_t i = 0; i < expected.size(); ++i) {
    EXPECT_EQ(expected[i].camera, b->observations[i].camera);
    EXPECT_EQ(expected[i].point, b->observations[i].point);
    EXPECT_EQ(expected[i].x, b->observations[i].x);
  }
}

TEST_F(BalTest, RealFileRoundTripsThroughWriteBal) {
  RISE_REQUIRE_DATASET(path, "bal/ladybug/problem-49-7776-pre.txt.bz2");
  const Result<BalProblem> a = ReadBal(path);
  ASSERT_TRUE(a.ok()) << a.status().message();
  const fs::path out = dir_ / "ladybug.txt";
  ASSERT_TRUE(WriteBal(*a, out).ok());
  const Result<BalProblem> b = ReadBal(out);
  ASSERT_TRUE(b.ok()) << b.status().message();
  EXPECT_TRUE(SameBal(*a, *b));
}

// ------------------------------------------------------- Problem bridging

TEST_F(BalTest, AddBalToProblemAndCopyBack) {
  const Result<BalProblem> r = ReadBal(WriteBytes("small.txt", SmallFile()));
  ASSERT_TRUE(r.ok());
  const BalProblem& bal = *r;
  Problem problem;
  RobustKernel kernel;
  kernel.type = LossType::kHuber;
  kernel.scale = 2.0;
  const BalProblemIds ids = AddBalToProblem(bal, kernel, &problem);
  ASSERT_EQ(ids.cameras.size(), 2u);
  ASSERT_EQ(ids.points.size(), 3u);
  EXPECT_EQ(problem.num_variables(), 5);
  ASSERT_EQ(problem.num_factors(), 4);
  for (int i = 0; i < 2; ++i) {
    EXPECT_EQ(ids.cameras[i], i);  // Cameras first.
    EXPECT_EQ(problem.manifold(ids.cameras[i]), Manifold::kBalCamera);
    EXPECT_EQ(problem.role(ids.cameras[i]), VariableRole::kCamera);
    EXPECT_EQ(problem.dim(ids.cameras[i]), 9);
    EXPECT_TRUE(std::equal(bal.camera(i), bal.camera(i) + 9, problem.values(ids.cameras[i])));
  }
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(ids.points[i], 2 + i);
    EXPECT_EQ(problem.manifold(ids.points[i]), Manifold::kEuclidean);
    EXPECT_EQ(problem.role(ids.points[i]), VariableRole::kPoint);
    EXPECT_EQ(problem.dim(ids.points[i]), 3);
  }
  for (int i = 0; i < 4; ++i) {
    const BalObservation& o = bal.observations[i];
    const auto* f = dynamic_cast<const BalReprojectionFactor*>(&problem.factor(i));
    ASSERT_NE(f, nullptr);
    EXPECT_EQ(f->variables(), (std::vector<int>{ids.cameras[o.camera], ids.points[o.point]}));
    EXPECT_EQ(f->observed().x(), o.x);
    EXPECT_EQ(f->observed().y(), o.y);
    EXPECT_EQ(problem.kernel(i).type, LossType::kHuber);
    EXPECT_EQ(problem.kernel(i).scale, 2.0);
  }

  for (int v = 0; v < problem.num_variables(); ++v) {
    for (int k = 0; k < problem.dim(v); ++k) problem.mutable_values(v)[k] = 100.0 * v + k;
  }
  BalProblem copy = bal;
  CopyEstimateToBal(problem, ids, &copy);
  EXPECT_EQ(copy.camera(1)[8], 108.0);
  EXPECT_EQ(copy.point(2)[1], 401.0);
  EXPECT_EQ(copy.observations.size(), bal.observations.size());
}

TEST(BalProblemObjective, SyntheticTruthHasZeroObjective) {
  const SyntheticBal scene = MakeSyntheticBal(SyntheticBalOptions());
  Problem problem;
  AddBalToProblem(scene.truth, RobustKernel(), &problem);
  EXPECT_EQ(problem.Objective(), 0.0);
  Problem noisy;
  AddBalToProblem(scene.problem, RobustKernel(), &noisy);
  EXPECT_GT(noisy.Objective(), 0.0);
}

}  // namespace
}  // namespace rise
