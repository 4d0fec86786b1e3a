// SPDX-License-Identifier: BSD-3-Clause
// Loop detection's measure: a sample of a view's descriptors shares a large
// fraction with a view of the same place and almost none with another
// place, for float and binary descriptors.
#include "sfm/loop_detection.h"

#include <random>
#include <vector>

#include <gtest/gtest.h>

namespace rise::internal {
namespace {

// A place is a set of descriptors; a view of it keeps a random 70% of them,
// perturbed, plus 30% unrelated ones.
class Places {
 public:
  Places(int places, int per_place, bool binary, unsigned seed) : binary_(binary), rng_(seed) {
    for (int p = 0; p < places; ++p) places_.push_back(Random(per_place));
  }

  ViewFeatures ViewOf(int place) {
    const DescriptorMatrix& base = places_[place];
    std::vector<std::vector<float>> float_rows;
    std::vector<std::vector<uint8_t>> byte_rows;
    std::bernoulli_distribution keep(0.7);
    const DescriptorMatrix other = Random(base.rows() * 3 / 10);
    auto add = [&](const DescriptorMatrix& m, int r, bool perturb) {
      if (binary_) {
        std::vector<uint8_t> row(m.uint8_row(r), m.uint8_row(r) + m.cols());
        std::uniform_int_distribution<int> bit(0, m.cols() * 8 - 1);
        for (int k = 0; perturb && k < 8; ++k) {
          const int b = bit(rng_);
          row[b / 8] ^= static_cast<uint8_t>(1u << (b % 8));
        }
        byte_rows.push_back(row);
      } else {
        std::vector<float> row(m.float_row(r), m.float_row(r) + m.cols());
        std::normal_distribution<float> noise(0.0f, 3.0f);
        for (float& x : row) x += perturb ? noise(rng_) : 0.0f;
        float_rows.push_back(row);
      }
    };
    for (int r = 0; r < base.rows(); ++r) {
      if (keep(rng_)) add(base, r, true);
    }
    for (int r = 0; r < other.rows(); ++r) add(other, r, false);
    const int rows = static_cast<int>(binary_ ? byte_rows.size() : float_rows.size());
    ViewFeatures f;
    f.type = binary_ ? FeatureType::kOrb : FeatureType::kSift;
    f.descriptors = DescriptorMatrix(rows, Cols(), binary_ ? DescriptorMatrix::Type::kUint8 : DescriptorMatrix::Type::kFloat32);
    for (int r = 0; r < rows; ++r) {
      for (int c = 0; c < Cols(); ++c) {
        if (binary_) {
          f.descriptors.mutable_uint8_row(r)[c] = byte_rows[r][c];
        } else {
          f.descriptors.mutable_float_row(r)[c] = float_rows[r][c];
        }
      }
    }
    f.keypoints.assign(rows, Eigen::Vector2d::Zero());
    return f;
  }

 private:
  int Cols() const { return binary_ ? 32 : 128; }
  DescriptorMatrix Random(int rows) {
    DescriptorMatrix m(rows, Cols(), binary_ ? DescriptorMatrix::Type::kUint8 : DescriptorMatrix::Type::kFloat32);
    std::uniform_int_distribution<int> byte(0, 255);
    std::uniform_real_distribution<float> value(0.0f, 100.0f);
    for (int r = 0; r < rows; ++r) {
      for (int c = 0; c < Cols(); ++c) {
        if (binary_) {
          m.mutable_uint8_row(r)[c] = static_cast<uint8_t>(byte(rng_));
        } else {
          m.mutable_float_row(r)[c] = value(rng_);
        }
      }
    }
    return m;
  }

  bool binary_;
  std::mt19937 rng_;
  std::vector<DescriptorMatrix> places_;
};

void ExpectTheSamePlaceShares(bool binary) {
  Places places(3, 800, binary, 7);
  const ViewFeatures first = places.ViewOf(0);
  const ViewFeatures again = places.ViewOf(0);
  const ViewFeatures elsewhere = places.ViewOf(1);
  const FeatureIndex index(first);
  const DescriptorMatrix sample_again = SampleRows(again.descriptors, 200);
  const DescriptorMatrix sample_elsewhere = SampleRows(elsewhere.descriptors, 200);
  ASSERT_EQ(sample_again.rows(), 200);
  // About 0.7 x 0.7 of the rows are the same place's in both views.
  EXPECT_GT(SharedFraction(sample_again, index, 0.8), 0.35);
  EXPECT_LT(SharedFraction(sample_elsewhere, index, 0.8), 0.05);
}

TEST(LoopDetectionTest, FloatDescriptorsOfTheSamePlaceAreShared) { ExpectTheSamePlaceShares(false); }

TEST(LoopDetectionTest, BinaryDescriptorsOfTheSamePlaceAreShared) { ExpectTheSamePlaceShares(true); }

TEST(LoopDetectionTest, SampleRowsSpreadsOverTheRowsAndKeepsSmallMatrices) {
  DescriptorMatrix m(10, 4, DescriptorMatrix::Type::kFloat32);
  for (int r = 0; r < 10; ++r) {
    for (int c = 0; c < 4; ++c) m.mutable_float_row(r)[c] = static_cast<float>(10 * r + c);
  }
  const DescriptorMatrix five = SampleRows(m, 5);
  ASSERT_EQ(five.rows(), 5);
  ASSERT_EQ(five.cols(), 4);
  for (int i = 0; i < 5; ++i) EXPECT_EQ(five.float_row(i)[1], static_cast<float>(10 * (2 * i) + 1));
  EXPECT_EQ(SampleRows(m, 50).rows(), 10);
  EXPECT_EQ(SampleRows(m, 0).rows(), 0);
  EXPECT_EQ(SharedFraction(SampleRows(m, 0), FeatureIndex(ViewFeatures()), 0.8), 0.0);
}

}  // namespace
}  // namespace rise::internal
