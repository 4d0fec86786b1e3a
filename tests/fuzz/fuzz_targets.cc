// SPDX-License-Identifier: BSD-3-Clause
#include "fuzz_targets.h"

#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <string_view>

#include "rise/io/bal.h"
#include "rise/io/colmap_text.h"
#include "rise/io/pose_graph.h"
#include "rise/model/problem.h"
#include "rise/model/robust_kernel.h"
#include "rise/sfm/calibration.h"

namespace rise::fuzz {
namespace {

namespace fs = std::filesystem;

[[noreturn]] void Broken(const char* target, const std::string& what) {
  std::fprintf(stderr, "%s: reader contract broken: %s\n", target, what.c_str());
  std::fflush(stderr);
  std::abort();
}

// One scratch folder per process (libFuzzer's -jobs/-fork run several),
// removed at exit; each input overwrites the previous one's files.
const fs::path& Scratch() {
  struct Dir {
    fs::path path;
    Dir() {
      path = fs::temp_directory_path() / ("rise-fuzz-" + std::to_string(::getpid()));
      fs::create_directories(path);
    }
    ~Dir() {
      std::error_code ec;
      fs::remove_all(path, ec);
    }
  };
  static const Dir dir;
  return dir.path;
}

void WriteBytes(const fs::path& path, std::string_view bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  if (!out) Broken("fuzz", "cannot write the scratch file " + path.string());
}

// RISE_FUZZ_VERBOSE=1 prints each input's outcome (replaying a corpus by hand).
void Outcome(const char* target, const Status& status) {
  static const bool verbose = std::getenv("RISE_FUZZ_VERBOSE") != nullptr;
  if (verbose) std::fprintf(stderr, "%s: %s\n", target, status.ok() ? "read" : status.message().c_str());
}

// True when the reader accepted the input; a refusal must name the file
// (every reader's errors start with the path they were given).
bool Accepted(const char* target, const Status& status, const fs::path& path) {
  Outcome(target, status);
  if (status.ok()) return true;
  if (status.message().rfind(path.string(), 0) != 0) {
    Broken(target, "error does not start with the file name: \"" + status.message() + "\"");
  }
  return false;
}

bool AllFinite(const double* v, size_t n) {
  for (size_t i = 0; i < n; ++i) {
    if (!std::isfinite(v[i])) return false;
  }
  return true;
}

}  // namespace

int FuzzBal(const uint8_t* data, size_t size) {
  const fs::path path = Scratch() / "problem.txt";
  WriteBytes(path, std::string_view(reinterpret_cast<const char*>(data), size));
  Result<BalProblem> bal = ReadBal(path);
  if (!Accepted("bal", bal.status(), path)) return 0;
  if (bal->cameras.size() % 9 != 0 || bal->points.size() % 3 != 0) Broken("bal", "partial camera or point");
  if (!AllFinite(bal->cameras.data(), bal->cameras.size()) || !AllFinite(bal->points.data(), bal->points.size())) {
    Broken("bal", "non-finite parameter accepted");
  }
  for (const BalObservation& o : bal->observations) {
    if (o.camera < 0 || o.camera >= bal->num_cameras() || o.point < 0 || o.point >= bal->num_points()) {
      Broken("bal", "observation index out of range accepted");
    }
    if (!std::isfinite(o.x) || !std::isfinite(o.y)) Broken("bal", "non-finite observation accepted");
  }
  // What every command does next: build the problem and evaluate it. The
  // objective may overflow to inf on absurd values; it must not crash.
  Problem problem;
  AddBalToProblem(*bal, RobustKernel{}, &problem);
  (void)problem.Objective();
  return 0;
}

int FuzzPoseGraph(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  const InformationConvention convention = static_cast<InformationConvention>(data[0] % 3);
  const fs::path path = Scratch() / "graph.g2o";
  WriteBytes(path, std::string_view(reinterpret_cast<const char*>(data + 1), size - 1));
  Result<PoseGraph> graph = ReadPoseGraph(path, convention);
  if (!Accepted("pose_graph", graph.status(), path)) return 0;
  if (graph->poses.empty()) Broken("pose_graph", "empty graph accepted");
  for (const auto& pose : graph->poses) {
    if (!AllFinite(pose.data(), pose.size())) Broken("pose_graph", "non-finite pose accepted");
  }
  for (const PoseGraph::Edge& e : graph->edges) {
    if (e.i < 0 || e.i >= graph->num_poses() || e.j < 0 || e.j >= graph->num_poses() || e.i == e.j) {
      Broken("pose_graph", "edge index out of range accepted");
    }
    if (!AllFinite(e.measurement.data(), 6) || !AllFinite(e.sqrt_information.data(), 36)) {
      Broken("pose_graph", "non-finite edge accepted");
    }
    for (int k = 0; k < 6; ++k) {
      if (!(e.sqrt_information(k, k) > 0.0)) Broken("pose_graph", "square-root information without a positive diagonal");
    }
  }
  Problem problem;
  AddPoseGraphToProblem(*graph, RobustKernel{}, &problem);
  (void)problem.Objective();
  return 0;
}

int FuzzColmapText(const uint8_t* data, size_t size) {
  const std::string_view all(reinterpret_cast<const char*>(data), size);
  std::string_view parts[3];
  std::string_view rest = all;
  for (int k = 0; k < 2; ++k) {
    const size_t at = rest.find("\n@@@\n");
    if (at == std::string_view::npos) {
      parts[k] = rest;
      rest = {};
      break;
    }
    parts[k] = rest.substr(0, at + 1);
    rest = rest.substr(at + 5);
  }
  parts[2] = rest;
  const fs::path dir = Scratch() / "model";
  fs::create_directories(dir);
  WriteBytes(dir / "cameras.txt", parts[0]);
  WriteBytes(dir / "images.txt", parts[1]);
  WriteBytes(dir / "points3D.txt", parts[2]);
  Result<ColmapModel> model = ReadColmapText(dir);
  if (!Accepted("colmap_text", model.status(), dir)) return 0;
  for (const ColmapImage& image : model->images) {
    if (!AllFinite(image.qvec.data(), 4) || !AllFinite(image.tvec.data(), 3)) Broken("colmap_text", "non-finite pose accepted");
  }
  for (const ColmapPoint3D& point : model->points) {
    if (!AllFinite(point.xyz.data(), 3)) Broken("colmap_text", "non-finite point accepted");
  }
  return 0;
}

int FuzzCalibration(const uint8_t* data, size_t size) {
  const fs::path path = Scratch() / "calibration.yml";
  WriteBytes(path, std::string_view(reinterpret_cast<const char*>(data), size));
  Result<CameraCalibration> calibration = ReadCalibration(path);
  if (!Accepted("calibration", calibration.status(), path)) return 0;
  const PinholeIntrinsics& k = calibration->intrinsics;
  if (!AllFinite(k.data(), k.size())) Broken("calibration", "non-finite intrinsics accepted");
  if (!(k[0] > 0.0) || !(k[1] > 0.0)) Broken("calibration", "non-positive focal length accepted");
  if (calibration->image_width < 0 || calibration->image_height < 0) Broken("calibration", "negative image size accepted");
  return 0;
}

}  // namespace rise::fuzz
