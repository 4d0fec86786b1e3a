// SPDX-License-Identifier: BSD-3-Clause
// The root's rank-k block update by hand, two doubles at a time (GCC's and
// Clang's generic vectors: SSE2 on x86-64, NEON on AArch64). A version with
// four at a time (AVX2 and FMA, chosen by the CPU) took 5% off ladybug-73's
// elimination when S was column-major and padded: too little for results
// that would depend on the CPU, since fused multiply-adds round differently.
// AVX2 without FMA (the same arithmetic, so the same results) gained nothing
// on S by block rows: 51.5 against 53.5 ns per 9 x 9 block of a late update.
#include <cstring>

#include "schur_kernels.h"

namespace rise::internal {
namespace {

typedef double Vec2 __attribute__((vector_size(16)));

inline Vec2 Load(const double* p) {
  Vec2 v;
  std::memcpy(&v, p, sizeof v);
  return v;
}

inline void Store(double* p, const Vec2& v) { std::memcpy(p, &v, sizeof v); }

// S(rc_a + x, rc_b + y) += sum_i (c B_i[y]) A_i[x]: each column of the block
// is loaded and stored once, its DA entries held in DA / 2 vectors and a
// scalar tail.
template <int Rows, int DA, int DB>
inline void OuterBody(
    double* S, int ld, int rc_a, int rc_b, const double* A, int stride_a, const double* B, int stride_b, double c) {
  constexpr int kVectors = DA / 2, kTail = DA % 2;
  Vec2 a[Rows][kVectors];
  double tail[Rows];
  for (int i = 0; i < Rows; ++i) {
    for (int q = 0; q < kVectors; ++q) a[i][q] = Load(A + i * stride_a + 2 * q);
    tail[i] = kTail ? A[i * stride_a + DA - 1] : 0.0;
  }
  for (int y = 0; y < DB; ++y) {
    double* col = S + static_cast<long>(rc_b + y) * ld + rc_a;
    Vec2 s[kVectors];
    for (int q = 0; q < kVectors; ++q) s[q] = Load(col + 2 * q);
    double st = kTail ? col[DA - 1] : 0.0;
    for (int i = 0; i < Rows; ++i) {
      const double coef = c * B[i * stride_b + y];
      for (int q = 0; q < kVectors; ++q) s[q] += coef * a[i][q];
      st += coef * tail[i];
    }
    for (int q = 0; q < kVectors; ++q) Store(col + 2 * q, s[q]);
    if (kTail) col[DA - 1] = st;
  }
}

template <int DA>
bool OuterRows(double* S, int ld, int rc_a, int rc_b, const double* A, int sa, const double* B, int sb, int rows, double c) {
  switch (rows) {
    case 1: OuterBody<1, DA, DA>(S, ld, rc_a, rc_b, A, sa, B, sb, c); return true;
    case 2: OuterBody<2, DA, DA>(S, ld, rc_a, rc_b, A, sa, B, sb, c); return true;
    case 3: OuterBody<3, DA, DA>(S, ld, rc_a, rc_b, A, sa, B, sb, c); return true;
    case 4: OuterBody<4, DA, DA>(S, ld, rc_a, rc_b, A, sa, B, sb, c); return true;
    case 6: OuterBody<6, DA, DA>(S, ld, rc_a, rc_b, A, sa, B, sb, c); return true;
    default: return false;
  }
}

}  // namespace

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
                        double c) {
  if (da == 9 && db == 9) return OuterRows<9>(S, ld, rc_a, rc_b, A, stride_a, B, stride_b, rows, c);
  if (da == 6 && db == 6) return OuterRows<6>(S, ld, rc_a, rc_b, A, stride_a, B, stride_b, rows, c);
  return false;
}

}  // namespace rise::internal
