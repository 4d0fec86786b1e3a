// SPDX-License-Identifier: BSD-3-Clause
#include "rise/io/synthetic_bal.h"

#include <cmath>
#include <cstdint>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "rise/core/camera.h"
#include "rise/core/check.h"
#include "rise/core/so3.h"

namespace rise {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kHalfWidthPx = 320.0;   // 640 x 480 image.
constexpr double kHalfHeightPx = 240.0;
constexpr double kMaxFocalPx = 1e4;
// Candidate draws per requested point before giving up; with focal_px <= 1e4
// far more than 1 in 1000 candidates is seen twice, so this is never reached.
constexpr std::int64_t kDrawsPerPoint = 10000;

// Random numbers from the raw engine output only: std::mt19937_64's sequence
// is fixed by the standard, the <random> distributions are not, and the scene
// must be identical with libstdc++, libc++ and MSVC.
class Random {
 public:
  explicit Random(std::uint64_t seed) : engine_(seed) {}

  // Uniform in [0, 1), 53 random bits.
  double Uniform() { return static_cast<double>(engine_() >> 11) * 0x1.0p-53; }
  double Uniform(double lo, double hi) { return lo + (hi - lo) * Uniform(); }
  // Uniform in {0, ..., n - 1}; the bias of the multiply is below 2^-53 * n.
  std::int64_t UniformIndex(std::int64_t n) {
    const auto i = static_cast<std::int64_t>(Uniform() * static_cast<double>(n));
    return i < n ? i : n - 1;
  }
  // Standard normal by Box-Muller; no cached second value, so every call
  // consumes exactly two engine outputs (easy to reason about determinism).
  double Normal() {
    const double u1 = 1.0 - Uniform();  // (0, 1]: log stays finite.
    const double u2 = Uniform();
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * kPi * u2);
  }
  Eigen::Vector3d Normal3() {
    const double x = Normal();
    const double y = Normal();
    const double z = Normal();
    return Eigen::Vector3d(x, y, z);
  }
  Eigen::Vector3d UnitVector() {
    for (;;) {
      const Eigen::Vector3d v = Normal3();
      const double n = v.norm();
      if (n > 1e-12) return v / n;
    }
  }

 private:
  std::mt19937_64 engine_;
};

// A BAL camera at `centre` looking at `target` with world +y roughly up in the
// image. BAL looks down -z (P = R X + t, p = -P.xy / P.z), so the camera's z
// axis points from the target back to the camera, x to the image's right, y up.
std::vector<double> LookAtCamera(const Eigen::Vector3d& centre,
                                 const Eigen::Vector3d& target,
                                 double f,
                                 double k1,
                                 double k2) {
  const Eigen::Vector3d forward = (target - centre).normalized();
  const Eigen::Vector3d z_axis = -forward;
  const Eigen::Vector3d x_axis = forward.cross(Eigen::Vector3d::UnitY()).normalized();
  const Eigen::Vector3d y_axis = z_axis.cross(x_axis);
  Eigen::Matrix3d cam_from_world;
  cam_from_world.row(0) = x_axis.transpose();
  cam_from_world.row(1) = y_axis.transpose();
  cam_from_world.row(2) = z_axis.transpose();
  const Eigen::Vector3d w = RotationMatrixToAngleAxis(cam_from_world);
  const Eigen::Vector3d t = -cam_from_world * centre;
  return {w.x(), w.y(), w.z(), t.x(), t.y(), t.z(), f, k1, k2};
}

// Whether `camera` sees `point` in front of it and inside the image; the
// projection goes to `pixel`.
bool Sees(const double* camera, const double* point, double* pixel) {
  const Eigen::Matrix3d R = AngleAxisToRotationMatrix(Eigen::Map<const Eigen::Vector3d>(camera));
  const Eigen::Vector3d P = R * Eigen::Map<const Eigen::Vector3d>(point) + Eigen::Map<const Eigen::Vector3d>(camera + 3);
  if (!(P.z() < 0.0)) return false;
  if (!ProjectBal(camera, point, pixel, nullptr, nullptr)) return false;
  return std::abs(pixel[0]) <= kHalfWidthPx && std::abs(pixel[1]) <= kHalfHeightPx;
}

std::string Field(const char* name, double value) {
  return std::string("SyntheticBalOptions::") + name + " = " + std::to_string(value);
}

}  // namespace

Status SyntheticBalOptions::Validate() const {
  if (num_cameras < 2) {
    return Status::InvalidArgument("SyntheticBalOptions::num_cameras = " + std::to_string(num_cameras) +
                                   ": must be >= 2 (every point must be seen twice)");
  }
  if (num_points < 1) {
    return Status::InvalidArgument("SyntheticBalOptions::num_points = " + std::to_string(num_points) +
                                   ": must be >= 1");
  }
  if (!(pixel_noise >= 0.0) || !std::isfinite(pixel_noise)) {
    return Status::InvalidArgument(Field("pixel_noise", pixel_noise) + ": must be finite and >= 0");
  }
  if (!(outlier_fraction >= 0.0 && outlier_fraction <= 1.0)) {
    return Status::InvalidArgument(Field("outlier_fraction", outlier_fraction) + ": must be in [0, 1]");
  }
  if (!(camera_perturbation >= 0.0) || !std::isfinite(camera_perturbation)) {
    return Status::InvalidArgument(Field("camera_perturbation", camera_perturbation) + ": must be finite and >= 0");
  }
  if (!(point_perturbation >= 0.0) || !std::isfinite(point_perturbation)) {
    return Status::InvalidArgument(Field("point_perturbation", point_perturbation) + ": must be finite and >= 0");
  }
  if (!(focal_px > 0.0 && focal_px <= kMaxFocalPx)) {
    return Status::InvalidArgument(Field("focal_px", focal_px) + ": must be in (0, 1e4]");
  }
  // Beyond |k| = 1 the radial polynomial folds the 640 x 480 image over
  // (1 + k1 r^2 + k2 r^4 <= 0 inside it) or throws every point out of it, and
  // no placement of points is seen twice: the generator would draw forever.
  if (!(std::abs(k1) <= 1.0) || !(std::abs(k2) <= 1.0)) {
    return Status::InvalidArgument(Field("k1", k1) + ", k2 = " + std::to_string(k2) + ": must be in [-1, 1]");
  }
  return Status::Ok();
}

SyntheticBal MakeSyntheticBal(const SyntheticBalOptions& options) {
  if (const Status s = options.Validate(); !s.ok()) {
    RISE_CHECK(false) << s.message();
  }
  Random rng(options.seed);
  SyntheticBal out;
  BalProblem& truth = out.truth;

  // Cameras: evenly spread around a ring with jitter in angle, radius and
  // height, each aimed at a point near the centre (so the views are not all
  // exactly coplanar and the problem has no accidental symmetry).
  const int nc = options.num_cameras;
  truth.cameras.reserve(9 * static_cast<size_t>(nc));
  for (int i = 0; i < nc; ++i) {
    const double angle = 2.0 * kPi * (i + rng.Uniform(-0.15, 0.15)) / nc;
    const double radius = rng.Uniform(4.0, 6.0);
    const double height = rng.Uniform(-0.75, 0.75);
    const Eigen::Vector3d centre(radius * std::cos(angle), height, radius * std::sin(angle));
    const Eigen::Vector3d target(rng.Uniform(-0.1, 0.1), rng.Uniform(-0.1, 0.1), rng.Uniform(-0.1, 0.1));
    const std::vector<double> camera = LookAtCamera(centre, target, options.focal_px, options.k1, options.k2);
    truth.cameras.insert(truth.cameras.end(), camera.begin(), camera.end());
  }

  // Points: draw candidates until num_points of them are seen by two or more
  // cameras. Observations are appended per point in camera order, which gives
  // the BAL files' sort (point, then camera) for free.
  const int np = options.num_points;
  truth.points.reserve(3 * static_cast<size_t>(np));
  std::vector<BalObservation> seen;
  seen.reserve(nc);
  const std::int64_t max_draws = kDrawsPerPoint * np + 1000;
  std::int64_t draws = 0;
  while (truth.num_points() < np) {
    RISE_CHECK(draws++ < max_draws) << "MakeSyntheticBal: only " << truth.num_points() << " of " << np
                                    << " points are seen by two cameras after " << max_draws << " draws";
    const double X[3] = {rng.Uniform(-1.0, 1.0), rng.Uniform(-1.0, 1.0), rng.Uniform(-1.0, 1.0)};
    seen.clear();
    for (int c = 0; c < nc; ++c) {
      double u[2];
      if (Sees(truth.camera(c), X, u)) seen.push_back({c, truth.num_points(), u[0], u[1]});
    }
    if (seen.size() < 2) continue;
    truth.points.insert(truth.points.end(), X, X + 3);
    truth.observations.insert(truth.observations.end(), seen.begin(), seen.end());
  }

  // The noisy problem. The order of the draws below is part of the output's
  // definition: changing it changes every scene.
  BalProblem& problem = out.problem;
  problem.observations = truth.observations;
  for (BalObservation& o : problem.observations) {
    o.x += options.pixel_noise * rng.Normal();
    o.y += options.pixel_noise * rng.Normal();
  }
  // Exactly round(fraction * n) distinct outliers, chosen by a partial
  // Fisher-Yates shuffle.
  const auto num_obs = static_cast<std::int64_t>(problem.observations.size());
  const auto num_outliers = static_cast<std::int64_t>(std::llround(options.outlier_fraction * num_obs));
  std::vector<std::int64_t> order(num_obs);
  for (std::int64_t i = 0; i < num_obs; ++i) order[i] = i;
  for (std::int64_t k = 0; k < num_outliers; ++k) {
    std::swap(order[k], order[k + rng.UniformIndex(num_obs - k)]);
    const double magnitude = rng.Uniform(10.0, 60.0);
    const double direction = rng.Uniform(0.0, 2.0 * kPi);
    BalObservation& o = problem.observations[order[k]];
    o.x += magnitude * std::cos(direction);
    o.y += magnitude * std::sin(direction);
  }

  problem.cameras = truth.cameras;
  for (int c = 0; c < nc; ++c) {
    double* camera = problem.camera(c);
    const Eigen::Vector3d dw = options.camera_perturbation * rng.UnitVector();
    const Eigen::Vector3d w = LeftPlus(Eigen::Map<const Eigen::Vector3d>(camera), dw);
    const Eigen::Vector3d dt = options.camera_perturbation * rng.Normal3();
    for (int k = 0; k < 3; ++k) {
      camera[k] = w[k];
      camera[3 + k] += dt[k];
    }
    camera[6] *= 1.0 + 0.01 * rng.Normal();  // Focal 1% off; k1, k2 start at the truth.
  }
  problem.points = truth.points;
  for (int p = 0; p < np; ++p) {
    const Eigen::Vector3d dx = options.point_perturbation * rng.Normal3();
    for (int k = 0; k < 3; ++k) problem.point(p)[k] += dx[k];
  }
  return out;
}

}  // namespace rise
