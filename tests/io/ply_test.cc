// SPDX-License-Identifier: BSD-3-Clause
#include <unistd.h>

#include <cstdint>
#include <cstring>
#include <fstream>
#include <sstream>
#include <string>

#include <gtest/gtest.h>

#include "rise/core/camera.h"
#include "rise/io/bal.h"
#include "rise/io/synthetic_bal.h"

namespace rise {
namespace {

namespace fs = std::filesystem;

class PlyTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = fs::temp_directory_path() / ("rise_ply_test_" + std::to_string(::getpid()) + "_" + info->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }
  fs::path dir_;
};

std::string Slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// Decodes a little-endian float without assuming the host's byte order.
float LittleEndianFloat(const std::string& bytes, size_t at) {
  std::uint32_t u = 0;
  for (int b = 0; b < 4; ++b) u |= static_cast<std::uint32_t>(static_cast<unsigned char>(bytes[at + b])) << (8 * b);
  float f;
  std::memcpy(&f, &u, sizeof(f));
  return f;
}

TEST_F(PlyTest, HeaderVerticesAndColours) {
  SyntheticBalOptions options;
  options.num_cameras = 5;
  options.num_points = 37;
  const BalProblem bal = MakeSyntheticBal(options).truth;
  const fs::path p = dir_ / "scene.ply";
  const Status s = WritePly(bal, p);
  ASSERT_TRUE(s.ok()) << s.message();
  const std::string data = Slurp(p);

  const std::string end = "end_header\n";
  const size_t header_size = data.find(end) + end.size();
  ASSERT_NE(data.find(end), std::string::npos);
  const std::string header = data.substr(0, header_size);
  EXPECT_EQ(header.rfind("ply\nformat binary_little_endian 1.0\n", 0), 0u) << header;
  EXPECT_NE(header.find("\nelement vertex 42\n"), std::string::npos) << header;
  EXPECT_NE(header.find("property float x\nproperty float y\nproperty float z\n"
                        "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n"),
            std::string::npos)
      << header;
  const int num_vertices = bal.num_points() + bal.num_cameras();
  ASSERT_EQ(data.size(), header_size + 15u * num_vertices);

  for (int i = 0; i < num_vertices; ++i) {
    const size_t at = header_size + 15u * i;
    const bool is_camera = i >= bal.num_points();
    const Eigen::Vector3d expected =
        is_camera ? BalCameraCenter(bal.camera(i - bal.num_points()))
                  : Eigen::Vector3d(bal.point(i)[0], bal.point(i)[1], bal.point(i)[2]);
    for (int k = 0; k < 3; ++k) EXPECT_EQ(LittleEndianFloat(data, at + 4 * k), static_cast<float>(expected[k]));
    const auto r = static_cast<unsigned char>(data[at + 12]);
    const auto g = static_cast<unsigned char>(data[at + 13]);
    const auto b = static_cast<unsigned char>(data[at + 14]);
    if (is_camera) {
      EXPECT_EQ(r, 255);
      EXPECT_EQ(g, 0);
      EXPECT_EQ(b, 0);
    } else {
      EXPECT_EQ(r, 200);
      EXPECT_EQ(g, 200);
      EXPECT_EQ(b, 200);
    }
  }
}

TEST_F(PlyTest, UnwritableDirectoryFailsCleanly) {
  const fs::path p = dir_ / "missing" / "scene.ply";
  const Status s = WritePly(BalProblem(), p);
  EXPECT_EQ(s.code(), Status::Code::kIoError);
  EXPECT_FALSE(fs::exists(dir_ / "missing"));
}

}  // namespace
}  // namespace rise
