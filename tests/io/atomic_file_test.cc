// SPDX-License-Identifier: BSD-3-Clause
#include "rise/io/atomic_file.h"

#include <unistd.h>

#include <fstream>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include <gtest/gtest.h>

namespace rise {
namespace {

namespace fs = std::filesystem;

class AtomicFileTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = fs::temp_directory_path() / ("rise_atomic_file_test_" + std::to_string(::getpid()) + "_" + info->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }

  static std::string Slurp(const fs::path& p) {
    std::ifstream in(p, std::ios::binary);
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
  }
  std::vector<std::string> Entries() const {
    std::vector<std::string> names;
    for (const auto& e : fs::directory_iterator(dir_)) names.push_back(e.path().filename().string());
    return names;
  }

  fs::path dir_;
};

Status WriteText(std::ostream& out, const std::string& text) {
  out << text;
  return Status::Ok();
}

TEST_F(AtomicFileTest, WritesNewFileAndLeavesNoTemporary) {
  const fs::path p = dir_ / "out.txt";
  const Status s = WriteFileAtomically(p, [](std::ostream& out) { return WriteText(out, "hello\nworld\n"); });
  ASSERT_TRUE(s.ok()) << s.message();
  EXPECT_EQ(Slurp(p), "hello\nworld\n");
  EXPECT_EQ(Entries(), std::vector<std::string>{"out.txt"});
}

TEST_F(AtomicFileTest, BinaryModeKeepsBytes) {
  const fs::path p = dir_ / "out.bin";
  const std::string bytes("a\0b\r\n\xff", 6);
  ASSERT_TRUE(WriteFileAtomically(p, [&](std::ostream& out) { return WriteText(out, bytes); }, true).ok());
  EXPECT_EQ(Slurp(p), bytes);
}

TEST_F(AtomicFileTest, TransactionAddTextPublishesOnCommitOnly) {
  const fs::path report = dir_ / "report.json", image = dir_ / "plot.png";
  const std::string bytes("\x89PNG\0\r\n", 7);
  FileTransaction outputs;
  ASSERT_TRUE(outputs.AddText(report, "{}\n").ok());
  ASSERT_TRUE(outputs.AddText(image, bytes, /*binary=*/true).ok());
  EXPECT_FALSE(fs::exists(report));
  EXPECT_FALSE(fs::exists(image));
  ASSERT_TRUE(outputs.Commit().ok());
  EXPECT_EQ(Slurp(report), "{}\n");
  EXPECT_EQ(Slurp(image), bytes);
  EXPECT_EQ(Entries().size(), 2u);
}

TEST_F(AtomicFileTest, ReplacesExistingFile) {
  const fs::path p = dir_ / "out.txt";
  std::ofstream(p) << "old content";
  ASSERT_TRUE(WriteFileAtomically(p, [](std::ostream& out) { return WriteText(out, "new"); }).ok());
  EXPECT_EQ(Slurp(p), "new");
  EXPECT_EQ(Entries().size(), 1u);
}

TEST_F(AtomicFileTest, NonexistentDirectoryFailsAndCreatesNothing) {
  const fs::path missing = dir_ / "no" / "such" / "dir";
  const fs::path p = missing / "out.txt";
  bool called = false;
  const Status s = WriteFileAtomically(p, [&](std::ostream& out) {
    called = true;
    return WriteText(out, "x");
  });
  EXPECT_FALSE(s.ok());
  EXPECT_EQ(s.code(), Status::Code::kIoError);
  EXPECT_NE(s.message().find(p.string()), std::string::npos) << s.message();
  EXPECT_FALSE(called);
  EXPECT_FALSE(fs::exists(dir_ / "no"));
  EXPECT_TRUE(Entries().empty());
}

TEST_F(AtomicFileTest, FailingWriterLeavesOldContent) {
  const fs::path p = dir_ / "out.txt";
  std::ofstream(p) << "precious";
  const Status s = WriteFileAtomically(p, [](std::ostream& out) {
    out << "half written garbage";
    return Status::InvalidArgument("writer gave up");
  });
  EXPECT_EQ(s.code(), Status::Code::kInvalidArgument);
  EXPECT_EQ(s.message(), "writer gave up");  // The writer's own error, unchanged.
  EXPECT_EQ(Slurp(p), "precious");
  EXPECT_EQ(Entries(), std::vector<std::string>{"out.txt"});
}

TEST_F(AtomicFileTest, FailedStreamIsAnError) {
  const fs::path p = dir_ / "out.txt";
  std::ofstream(p) << "precious";
  const Status s = WriteFileAtomically(p, [](std::ostream& out) {
    out << "partial";
    out.setstate(std::ios::badbit);  // As a full disk would.
    return Status::Ok();
  });
  EXPECT_EQ(s.code(), Status::Code::kIoError);
  EXPECT_EQ(Slurp(p), "precious");
  EXPECT_EQ(Entries().size(), 1u);
}

TEST_F(AtomicFileTest, ThrowingWriterRemovesTemporary) {
  const fs::path p = dir_ / "out.txt";
  std::ofstream(p) << "precious";
  EXPECT_THROW(WriteFileAtomically(p,
                                   [](std::ostream& out) -> Status {
                                     out << "partial";
                                     throw std::runtime_error("boom");
                                   }),
               std::runtime_error);
  EXPECT_EQ(Slurp(p), "precious");
  EXPECT_EQ(Entries().size(), 1u);
}

TEST_F(AtomicFileTest, DirectoryAsTargetFailsAndStaysADirectory) {
  const fs::path p = dir_ / "sub";
  fs::create_directory(p);
  std::ofstream(p / "inside.txt") << "keep";
  const Status s = WriteFileAtomically(p, [](std::ostream& out) { return WriteText(out, "x"); });
  EXPECT_EQ(s.code(), Status::Code::kIoError);
  EXPECT_TRUE(fs::is_directory(p));
  EXPECT_EQ(Slurp(p / "inside.txt"), "keep");
  EXPECT_EQ(Entries(), std::vector<std::string>{"sub"});
}

// The commands call these before any work, so their messages must say what
// is missing; they never create anything.
TEST_F(AtomicFileTest, WritableChecksNameWhatIsMissing) {
  EXPECT_TRUE(CheckWritable(dir_ / "new.txt").ok());
  const Status missing = CheckWritable(dir_ / "absent" / "x.txt");
  ASSERT_FALSE(missing.ok());
  EXPECT_NE(missing.message().find("absent' does not exist"), std::string::npos) << missing.message();
  const Status folder = CheckWritable(dir_);
  ASSERT_FALSE(folder.ok());
  EXPECT_NE(folder.message().find("is a folder"), std::string::npos) << folder.message();
  std::ofstream(dir_ / "file") << "x";
  const Status under_file = CheckWritable(dir_ / "file" / "x.txt");
  ASSERT_FALSE(under_file.ok());
  EXPECT_NE(under_file.message().find("is not a folder"), std::string::npos) << under_file.message();
  EXPECT_FALSE(CheckWritable("").ok());

  // A folder to be created: its nearest existing ancestor decides.
  EXPECT_TRUE(CheckWritableFolder(dir_).ok());
  EXPECT_TRUE(CheckWritableFolder(dir_ / "a" / "b").ok());
  const Status folder_under_file = CheckWritableFolder(dir_ / "file" / "out");
  ASSERT_FALSE(folder_under_file.ok());
  EXPECT_NE(folder_under_file.message().find("is not a folder"), std::string::npos) << folder_under_file.message();
  EXPECT_EQ(Entries(), std::vector<std::string>{"file"});
}

TEST_F(AtomicFileTest, KeepsPermissionsOfReplacedFile) {
  const fs::path p = dir_ / "out.txt";
  std::ofstream(p) << "old";
  fs::permissions(p, fs::perms::owner_read | fs::perms::owner_write, fs::perm_options::replace);
  ASSERT_TRUE(WriteFileAtomically(p, [](std::ostream& out) { return WriteText(out, "new"); }).ok());
  EXPECT_EQ(fs::status(p).permissions() & fs::perms::all, fs::perms::owner_read | fs::perms::owner_write);
}

}  // namespace
}  // namespace rise
