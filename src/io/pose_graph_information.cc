// SPDX-License-Identifier: BSD-3-Clause
#include "pose_graph_information.h"

#include <cmath>

#include <Eigen/Cholesky>

namespace rise::internal {
namespace {

// File order is (translation, rotation); rise's is (rotation, translation):
// rise index r is file index kFileIndex[r] (the permutation is its own inverse).
constexpr int kFileIndex[6] = {3, 4, 5, 0, 1, 2};

Matrix6d Permute(const Matrix6d& m) {
  Matrix6d out;
  for (int r = 0; r < 6; ++r) {
    for (int c = 0; c < 6; ++c) out(r, c) = m(kFileIndex[r], kFileIndex[c]);
  }
  return out;
}

// g2o's rotation error is qvec = phi / 2 to first order (pose_graph.h):
// Lambda_phi = D^T Lambda_q D with D = diag(I, I/2) in g2o's order. `inverse`
// undoes it (D^-T Lambda_phi D^-1).
void ScaleQuatBlocks(bool inverse, Matrix6d* lambda_file) {
  const double block = inverse ? 4.0 : 0.25;
  const double cross = inverse ? 2.0 : 0.5;
  lambda_file->bottomRightCorner<3, 3>() *= block;
  lambda_file->topRightCorner<3, 3>() *= cross;
  lambda_file->bottomLeftCorner<3, 3>() *= cross;
}

}  // namespace

bool FileMatrixToSqrtInformation(const Matrix6d& upper, bool square_root, EdgeMatrixLayout layout, Matrix6d* S) {
  const Matrix6d M = upper.triangularView<Eigen::Upper>();
  Matrix6d lambda_file;
  if (square_root) {
    lambda_file = M.transpose() * M;
  } else {
    lambda_file = M.selfadjointView<Eigen::Upper>();
  }
  if (layout == EdgeMatrixLayout::kSe3Quat) ScaleQuatBlocks(/*inverse=*/false, &lambda_file);
  const Matrix6d lambda = Permute(lambda_file);
  const Eigen::LLT<Matrix6d> llt(lambda);
  if (llt.info() != Eigen::Success) return false;
  *S = llt.matrixU();
  // A pivot this small relative to its diagonal means a numerically singular
  // matrix that rounding let through.
  for (int k = 0; k < 6; ++k) {
    if (!std::isfinite((*S)(k, k)) || !((*S)(k, k) * (*S)(k, k) > 1e-12 * lambda(k, k))) return false;
  }
  return true;
}

std::array<double, 21> SqrtInformationToFileEntries(const Matrix6d& S, bool square_root, EdgeMatrixLayout layout) {
  Matrix6d lambda_file = Permute(S.transpose() * S);
  if (layout == EdgeMatrixLayout::kSe3Quat) ScaleQuatBlocks(/*inverse=*/true, &lambda_file);
  Matrix6d M;
  if (square_root) {
    // S is a valid square root of a positive-definite matrix, so this LLT
    // succeeds; its upper factor is what FileMatrixToSqrtInformation reads.
    M = Eigen::LLT<Matrix6d>(lambda_file).matrixU();
  } else {
    M = lambda_file;
  }
  std::array<double, 21> entries;
  int k = 0;
  for (int r = 0; r < 6; ++r) {
    for (int c = r; c < 6; ++c) entries[k++] = M(r, c);
  }
  return entries;
}

}  // namespace rise::internal
