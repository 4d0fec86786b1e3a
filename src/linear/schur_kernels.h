// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_SRC_LINEAR_SCHUR_KERNELS_H_
#define RISE_SRC_LINEAR_SCHUR_KERNELS_H_

// The small dense kernels SchurSquareRootFactor is made of: rank-k updates
// of the dense root, a point's rows times a root variable's entries, and a
// point's coupling to one root variable.
#include <Eigen/Core>

namespace rise::internal {

// A = L L^T in place (lower triangle; false when A is not positive
// definite), right-looking by panels of 96 columns, the panel below the
// diagonal and the trailing update split over `threads`: Eigen's LLT runs on
// one thread, and BA's dense root reaches 657 columns (ladybug-73). Only the
// lower triangle is read and written. Not for use inside ParallelFor.
bool ParallelLowerCholesky(Eigen::Ref<Eigen::MatrixXd> A, int threads);

// A pivot this small against its column's norm counts as singular, as
// IncrementalOptions::singular_tolerance does for the whole factor: rounding
// in a rank-deficient block leaves pivots near 1e-16 of its scale.
inline constexpr double kSingularPivot = 1e-12;

// S(rc_a + x, rc_b + y) += c * sum_i A_i[x] B_i[y], A_i = A + i * stride_a
// (da values), B_i = B + i * stride_b (db values): the rank-`rows` product
// that every update of the root is made of. S is column-major, leading
// dimension ld.
inline void AddOuter(double* S,
                     int ld,
                     int rc_a,
                     int rc_b,
                     const double* A,
                     int stride_a,
                     const double* B,
                     int stride_b,
                     int rows,
                     int da,
                     int db,
                     double c) {
  for (int y = 0; y < db; ++y) {
    double* col = S + static_cast<long>(rc_b + y) * ld + rc_a;
    for (int i = 0; i < rows; ++i) {
      const double coef = c * B[i * stride_b + y];
      if (coef == 0.0) continue;
      const double* a = A + i * stride_a;
      for (int x = 0; x < da; ++x) col[x] += coef * a[x];
    }
  }
}

// AddOuter for 9 x 9 and 6 x 6 blocks of 1-4 or 6 rows (schur_kernels.cc),
// each column of the block loaded and stored once, two doubles at a time.
// The scatter into S is bound by its loads and stores: the Eigen
// fixed-size product it replaced (c times a temporary A^T B) took 43 ns per
// 2-row 9 x 9 block where this takes 27 (blocks scattered over a 657-column
// root), and the online feeds' elimination fell from 0.236-0.254 to
// 0.209-0.218 s (ladybug-73) and 0.218-0.227 to 0.198-0.217 s (dubrovnik-16).
// False for any other shape.
bool AddOuterVectorized(double* S,
                        int ld,
                        int rc_a,
                        int rc_b,
                        const double* A,
                        int stride_a,
                        const double* B,
                        int stride_b,
                        int rows,
                        int da,
                        int db,
                        double c);

// AddOuterVectorized where it has the shape, else AddOuter.
inline void AddOuterBlock(double* S,
                          int ld,
                          int rc_a,
                          int rc_b,
                          const double* A,
                          int stride_a,
                          const double* B,
                          int stride_b,
                          int rows,
                          int da,
                          int db,
                          double c) {
  if (AddOuterVectorized(S, ld, rc_a, rc_b, A, stride_a, B, stride_b, rows, da, db, c)) return;
  AddOuter(S, ld, rc_a, rc_b, A, stride_a, B, stride_b, rows, da, db, c);
}

// out[i] += sign * sum_c A[i * stride + c] x[c] for i < rows, c < Cols: a
// point's rows of R_pc times one root variable's entries.
template <int Cols>
inline void AccumulateRows(const double* A, int stride, int rows, const double* x, double sign, double* out) {
  for (int i = 0; i < rows; ++i) {
    const double* a = A + i * stride;
    double s = 0.0;
    for (int c = 0; c < Cols; ++c) s += a[c] * x[c];
    out[i] += sign * s;
  }
}

inline void AccumulateBlock(
    const double* A, int stride, int rows, int cols, const double* x, double sign, double* out) {
  switch (cols) {
    case 9:
      return AccumulateRows<9>(A, stride, rows, x, sign, out);
    case 6:
      return AccumulateRows<6>(A, stride, rows, x, sign, out);
    case 3:
      return AccumulateRows<3>(A, stride, rows, x, sign, out);
    default:
      for (int i = 0; i < rows; ++i) {
        const double* a = A + i * stride;
        double s = 0.0;
        for (int c = 0; c < cols; ++c) s += a[c] * x[c];
        out[i] += sign * s;
      }
  }
}

// W(dim x da, row stride) += J_p^T J_a for a factor's k rows (J_p: k x dim,
// J_a: k x da, row-major): a point's coupling to one root variable.
inline void AccumulateCoupling(const double* Jp, const double* Ja, int k, int dim, int da, double* W, int stride) {
  if (k == 2 && dim == 3 && da == 9) {
    const Eigen::Map<const Eigen::Matrix<double, 2, 3, Eigen::RowMajor>> jp(Jp);
    const Eigen::Map<const Eigen::Matrix<double, 2, 9, Eigen::RowMajor>> ja(Ja);
    Eigen::Map<Eigen::Matrix<double, 3, 9, Eigen::RowMajor>, 0, Eigen::OuterStride<>> w(W,
                                                                                        Eigen::OuterStride<>(stride));
    w.noalias() += jp.transpose().lazyProduct(ja);
    return;
  }
  for (int row = 0; row < k; ++row) {
    const double* jp = Jp + row * dim;
    const double* ja = Ja + row * da;
    for (int i = 0; i < dim; ++i) {
      double* w = W + i * stride;
      const double c = jp[i];
      if (c == 0.0) continue;
      for (int x = 0; x < da; ++x) w[x] += c * ja[x];
    }
  }
}

}  // namespace rise::internal

#endif  // RISE_SRC_LINEAR_SCHUR_KERNELS_H_
