// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_IO_BAL_H_
#define RISE_IO_BAL_H_

#include <filesystem>
#include <vector>

#include "rise/core/status.h"
#include "rise/io/atomic_file.h"
#include "rise/model/problem.h"
#include "rise/model/robust_kernel.h"

namespace rise {

// One BAL observation: point `point` seen by camera `camera` at pixel (x, y),
// measured from the image centre with y up (BAL convention).
struct BalObservation {
  int camera = 0;
  int point = 0;
  double x = 0.0;
  double y = 0.0;
};

// A "Bundle Adjustment in the Large" problem, as in the file.
struct BalProblem {
  std::vector<BalObservation> observations;
  std::vector<double> cameras;  // 9 per camera: angle-axis, t, f, k1, k2.
  std::vector<double> points;   // 3 per point.

  int num_cameras() const { return static_cast<int>(cameras.size() / 9); }
  int num_points() const { return static_cast<int>(points.size() / 3); }
  int num_observations() const { return static_cast<int>(observations.size()); }
  double* camera(int i) { return &cameras[9 * i]; }
  const double* camera(int i) const { return &cameras[9 * i]; }
  double* point(int i) { return &points[3 * i]; }
  const double* point(int i) const { return &points[3 * i]; }
};

// Reads plain text or bzip2 (detected from the "BZh" magic, not the name).
// Token-based (blank lines and runs of spaces are fine). Whole or nothing:
// any malformed, truncated or inconsistent content (counts that do not match,
// index out of range, non-numeric or non-finite value, empty file, trailing
// garbage) gives a ParseError "path:line: what was expected, what was found".
Result<BalProblem> ReadBal(const std::filesystem::path& path);

// Writes BAL text (%.16e, round-trips exactly) to a temporary file next to
// `path`, then renames it over `path`: on failure `path` is untouched.
Status WriteBal(const BalProblem& bal, const std::filesystem::path& path);
// Stages the same file in `transaction` (published by its Commit).
Status WriteBal(const BalProblem& bal, const std::filesystem::path& path, FileTransaction* transaction);

// Binary little-endian PLY with the points (grey) and camera centres (red),
// viewable in MeshLab / CloudCompare. Atomic like WriteBal.
Status WritePly(const BalProblem& bal, const std::filesystem::path& path);
Status WritePly(const BalProblem& bal, const std::filesystem::path& path, FileTransaction* transaction);

// Variable ids of a BAL problem inside a Problem.
struct BalProblemIds {
  std::vector<int> cameras;  // Manifold::kBalCamera, VariableRole::kCamera.
  std::vector<int> points;   // Manifold::kEuclidean, VariableRole::kPoint.
};

// Adds every camera, point and observation (a BalReprojectionFactor with
// `kernel`, unit pixel sigma) to `problem`, in file order.
BalProblemIds AddBalToProblem(const BalProblem& bal, const RobustKernel& kernel, Problem* problem);

// Copies the current estimate of `problem` back into `bal`.
void CopyEstimateToBal(const Problem& problem, const BalProblemIds& ids, BalProblem* bal);

}  // namespace rise

#endif  // RISE_IO_BAL_H_
