// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_TESTS_TESTING_EIGEN_HELPERS_H_
#define RISE_TESTS_TESTING_EIGEN_HELPERS_H_

#include <random>

#include <Eigen/Core>

namespace rise::testing {

// A uniformly distributed unit vector. A near-zero draw is redrawn: its
// direction would be mostly rounding.
inline Eigen::Vector3d RandomUnit(std::mt19937* rng) {
  std::normal_distribution<double> normal(0.0, 1.0);
  Eigen::Vector3d v;
  do {
    v = Eigen::Vector3d(normal(*rng), normal(*rng), normal(*rng));
  } while (v.norm() < 1e-3);
  return v.normalized();
}

// Largest absolute entry: the error measure of the matrix identities the tests check.
inline double MaxAbs(const Eigen::MatrixXd& m) { return m.cwiseAbs().maxCoeff(); }

}  // namespace rise::testing

#endif  // RISE_TESTS_TESTING_EIGEN_HELPERS_H_
