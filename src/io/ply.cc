// SPDX-License-Identifier: BSD-3-Clause
#include <cstdint>
#include <cstring>
#include <string>

#include <Eigen/Core>

#include "rise/core/camera.h"
#include "rise/io/atomic_file.h"
#include "rise/io/bal.h"

namespace rise {
namespace {

constexpr int kVertexBytes = 3 * 4 + 3;  // float x, y, z; uchar r, g, b.

// Serialises byte by byte so the file is little-endian on any host.
void AppendVertex(const Eigen::Vector3d& p, unsigned char r, unsigned char g, unsigned char b, std::string* out) {
  for (int k = 0; k < 3; ++k) {
    const float f = static_cast<float>(p[k]);
    std::uint32_t u;
    std::memcpy(&u, &f, sizeof(u));
    for (int byte = 0; byte < 4; ++byte) out->push_back(static_cast<char>((u >> (8 * byte)) & 0xffu));
  }
  out->push_back(static_cast<char>(r));
  out->push_back(static_cast<char>(g));
  out->push_back(static_cast<char>(b));
}

}  // namespace

Status WritePly(const BalProblem& bal, const std::filesystem::path& path) {
  FileTransaction transaction;
  if (Status s = WritePly(bal, path, &transaction); !s.ok()) return s;
  return transaction.Commit();
}

Status WritePly(const BalProblem& bal, const std::filesystem::path& path, FileTransaction* transaction) {
  return transaction->Add(
      path,
      [&bal](std::ostream& out) -> Status {
        const long long num_vertices = static_cast<long long>(bal.num_points()) + bal.num_cameras();
        std::string data =
            "ply\n"
            "format binary_little_endian 1.0\n"
            "comment rise: " + std::to_string(bal.num_points()) + " points (grey), " +
            std::to_string(bal.num_cameras()) + " camera centres (red)\n"
            "element vertex " + std::to_string(num_vertices) + "\n"
            "property float x\n"
            "property float y\n"
            "property float z\n"
            "property uchar red\n"
            "property uchar green\n"
            "property uchar blue\n"
            "end_header\n";
        data.reserve(data.size() + static_cast<size_t>(num_vertices) * kVertexBytes);
        for (int i = 0; i < bal.num_points(); ++i) {
          AppendVertex(Eigen::Vector3d(bal.point(i)[0], bal.point(i)[1], bal.point(i)[2]), 200, 200, 200, &data);
        }
        for (int i = 0; i < bal.num_cameras(); ++i) {
          AppendVertex(BalCameraCenter(bal.camera(i)), 255, 0, 0, &data);
        }
        out.write(data.data(), static_cast<std::streamsize>(data.size()));
        return Status::Ok();
      },
      /*binary=*/true);
}

}  // namespace rise
