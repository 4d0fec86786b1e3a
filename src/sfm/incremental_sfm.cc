// SPDX-License-Identifier: BSD-3-Clause
#include "rise/sfm/incremental_sfm.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <unordered_map>
#include <utility>

#include <Eigen/Dense>
#include <opencv2/calib3d.hpp>

#include "rise/core/check.h"
#include "rise/core/parallel.h"
#include "rise/core/so3.h"
#include "rise/core/timer.h"
#include "rise/core/triangulation.h"
#include "rise/model/pinhole_reprojection_factor.h"
#include "rise/model/reduced_intrinsics_factor.h"
#include "rise/model/se3_factors.h"
#include "rise/solve/batch_solvers.h"
#include "rise/solve/refine_alone.h"

namespace rise {
namespace {

constexpr double kDegToRad = M_PI / 180.0;
// Points that must agree on a relative registration's baseline to set it.
constexpr int kMinScaleSupport = 3;
// How close an essential matrix's rotation must be to confirm a PnP pose
// with fewer than SfmOptions::pnp_min_inliers inliers.
constexpr double kMaxConfirmedRotationErrorDeg = 2.0;

int64_t Key(int image, int feature) { return (static_cast<int64_t>(image) << 32) | static_cast<uint32_t>(feature); }

Eigen::Matrix3d RotationOf(const double* pose) { return AngleAxisToRotationMatrix(Eigen::Vector3d(pose[0], pose[1], pose[2])); }

Eigen::Vector3d CentreOf(const double* pose) {
  return -RotationOf(pose).transpose() * Eigen::Vector3d(pose[3], pose[4], pose[5]);
}

// Largest angle, at X, between the rays to the given camera centres.
double MaxAngle(const std::vector<Eigen::Vector3d>& centres, const Eigen::Vector3d& X) {
  double best = 0.0;
  for (size_t i = 0; i < centres.size(); ++i) {
    for (size_t j = i + 1; j < centres.size(); ++j) {
      const Eigen::Vector3d a = centres[i] - X, b = centres[j] - X;
      const double c = a.dot(b) / std::max(a.norm() * b.norm(), 1e-300);
      best = std::max(best, std::acos(std::clamp(c, -1.0, 1.0)));
    }
  }
  return best;
}

}  // namespace

const char* IntrinsicsRefinementName(IntrinsicsRefinement r) {
  switch (r) {
    case IntrinsicsRefinement::kNone: return "none";
    case IntrinsicsRefinement::kFocal: return "focal";
    case IntrinsicsRefinement::kFocalRadial: return "radial";
  }
  return "?";
}

Result<IntrinsicsRefinement> ParseIntrinsicsRefinement(const std::string& name) {
  for (IntrinsicsRefinement r :
       {IntrinsicsRefinement::kNone, IntrinsicsRefinement::kFocal, IntrinsicsRefinement::kFocalRadial}) {
    if (name == IntrinsicsRefinementName(r)) return r;
  }
  return Status::InvalidArgument("intrinsics refinement '" + name + "': expected none, focal or radial");
}

SfmOptions SfmOptions::Defaults() {
  SfmOptions o;
  o.incremental = IncrementalOptions::OnlineBundleAdjustment();
  return o;
}

Status SfmOptions::Validate() const {
  if (Status s = features.Validate(); !s.ok()) return s;
  if (Status s = kernel.Validate(); !s.ok()) return s;
  if (Status s = incremental.Validate(); !s.ok()) return s;
  if (window < 1) return Status::InvalidArgument("window " + std::to_string(window) + ": must be >= 1");
  if (!(matching.ratio > 0.0 && matching.ratio <= 1.0)) {
    return Status::InvalidArgument("ratio " + std::to_string(matching.ratio) + ": must be in (0, 1]");
  }
  if (!(max_error_px > 0.0)) return Status::InvalidArgument("max_error_px: must be > 0");
  if (init_min_inliers < 8) return Status::InvalidArgument("init_min_inliers: must be >= 8");
  if (pnp_min_inliers < 6) return Status::InvalidArgument("pnp_min_inliers: must be >= 6");
  if (pnp_min_confirmed_inliers < 6) return Status::InvalidArgument("pnp_min_confirmed_inliers: must be >= 6");
  if (final_relinearizations < 0) return Status::InvalidArgument("final_relinearizations: must be >= 0");
  return Status::Ok();
}

struct IncrementalSfm::State {
  explicit State(const SfmOptions& options) : o(options), solver(options.incremental) {}

  struct View {
    std::string name;
    bool usable = false;
    ViewFeatures features;
    std::unique_ptr<FeatureIndex> index;  // built once; matched against up to `window` later views.
    std::vector<Eigen::Vector2d> rays;  // undistorted, per keypoint, under rays_for (see RaysOf).
    PinholeIntrinsics rays_for = PinholeIntrinsics::Zero();
    int camera = -1;
    bool registered = false;
    int pose_var = -1;
    std::vector<int> point_of;  // per keypoint: its 3-D point, or -1.
  };
  struct Camera {
    CameraCalibration calibration;
    int var = -1;
  };
  struct Point {
    int var = -1;
    std::vector<FeatureRef> observations;
    std::array<std::uint8_t, 3> rgb{{0, 0, 0}};
  };
  struct Pair {
    int a = 0, b = 0;
    TwoViewGeometry geometry;
  };
  struct FactorInfo {
    int image = 0, keypoint = 0, point = 0;
  };

  SfmOptions o;
  IncrementalSolver solver;
  bool have_calibration = false;
  CameraCalibration calibration;
  std::vector<View> views;
  std::vector<Camera> cameras;
  std::vector<Point> points;
  std::vector<FactorInfo> factors;  // per reprojection factor (the solver also has the scale's).
  std::vector<Pair> pairs;
  TrackBuilder builder;
  TrackSet tracks;
  std::unordered_map<int64_t, int> track_of;  // (image, feature) -> index in tracks.tracks.
  bool initialized = false;
  bool failed = false;
  bool polished = false;
  SfmReconstruction polished_result;
  int retriangulated_through = -1;  // updates done at the last re-triangulation pass (-1: none yet).
  std::vector<double> snapshot;     // the pass's parameter snapshot, kept (no allocation per view).

  const double* PoseOf(int view) const { return solver.problem().values(views[view].pose_var); }
  // The camera's current intrinsics (the estimate where refined).
  PinholeIntrinsics CameraIntrinsics(int camera) const {
    const Camera& c = cameras[camera];
    if (c.var < 0 || o.refine_intrinsics == IntrinsicsRefinement::kNone) return c.calibration.intrinsics;
    PinholeIntrinsics K;
    ReducedIntrinsicsReprojectionFactor::Expand(solver.problem().values(c.var), c.calibration.intrinsics,
                                                o.refine_intrinsics == IntrinsicsRefinement::kFocalRadial, &K);
    return K;
  }
  PinholeIntrinsics IntrinsicsOf(int view) const { return CameraIntrinsics(views[view].camera); }

  // Rays follow the intrinsics as RISE refines them.
  const std::vector<Eigen::Vector2d>& RaysOf(int view) {
    View& v = views[view];
    const PinholeIntrinsics K = IntrinsicsOf(view);
    if (v.rays.size() != v.features.keypoints.size() || K != v.rays_for) {
      v.rays = UndistortToRays(v.features.keypoints, K);
      v.rays_for = K;
    }
    return v.rays;
  }

  // The camera of an image size; a new one is guessed from the EXIF focal
  // length when there is one (and no calibration), as COLMAP does.
  int CameraFor(int width, int height, double exif_focal_px, std::string* error) {
    if (have_calibration) {
      if (cameras.empty()) {
        Camera c;
        c.calibration = calibration;
        if (c.calibration.image_width <= 0 || c.calibration.image_height <= 0) {
          // A file without image_width / image_height: it belongs to the images given.
          c.calibration.image_width = width;
          c.calibration.image_height = height;
        }
        cameras.push_back(c);
      }
      const CameraCalibration& k = cameras[0].calibration;
      if (k.image_width > 0 && (k.image_width != width || k.image_height != height)) {
        Result<CameraCalibration> scaled = ScaleCalibration(calibration, width, height);
        if (!scaled.ok() || std::abs(static_cast<double>(width) / height -
                                     static_cast<double>(k.image_width) / k.image_height) > 0.01) {
          *error = "image of " + std::to_string(width) + " x " + std::to_string(height) +
                   " pixels does not match the calibration's " + std::to_string(k.image_width) + " x " +
                   std::to_string(k.image_height);
          return -1;
        }
        for (size_t i = 0; i < cameras.size(); ++i) {
          if (cameras[i].calibration.image_width == width && cameras[i].calibration.image_height == height) {
            return static_cast<int>(i);
          }
        }
        Camera c;
        c.calibration = *scaled;
        cameras.push_back(c);
        return static_cast<int>(cameras.size()) - 1;
      }
      return 0;
    }
    for (size_t i = 0; i < cameras.size(); ++i) {
      if (cameras[i].calibration.image_width == width && cameras[i].calibration.image_height == height) {
        return static_cast<int>(i);
      }
    }
    Camera c;
    c.calibration = exif_focal_px > 0.0 ? GuessIntrinsics(width, height, exif_focal_px) : GuessIntrinsics(width, height);
    cameras.push_back(c);
    return static_cast<int>(cameras.size()) - 1;
  }

  void RebuildTracks() {
    tracks = builder.Build();
    track_of.clear();
    for (size_t t = 0; t < tracks.tracks.size(); ++t) {
      for (const FeatureRef& f : tracks.tracks[t].features) track_of[Key(f.image, f.feature)] = static_cast<int>(t);
    }
  }

  void AddObservation(int point, int view, int keypoint) {
    View& v = views[view];
    Camera& cam = cameras[v.camera];
    std::unique_ptr<Factor> factor;
    if (o.refine_intrinsics == IntrinsicsRefinement::kNone) {
      factor = std::make_unique<PinholeReprojectionFactor>(v.pose_var, cam.var, points[point].var,
                                                           v.features.keypoints[keypoint], 1.0);
    } else {
      factor = std::make_unique<ReducedIntrinsicsReprojectionFactor>(
          v.pose_var, cam.var, points[point].var, cam.calibration.intrinsics,
          o.refine_intrinsics == IntrinsicsRefinement::kFocalRadial, v.features.keypoints[keypoint]);
    }
    solver.AddFactor(std::move(factor), o.kernel);
    factors.push_back({view, keypoint, point});
    v.point_of[keypoint] = point;
    points[point].observations.push_back({view, keypoint});
  }

  // Pixel error of a world point under a cam_from_world pose of the view;
  // < 0 when behind it.
  double ErrorAt(const double* pose, int view, const Eigen::Vector3d& X, int keypoint) const {
    double px[2];
    if (!ProjectPinholeRadTan(pose, IntrinsicsOf(view).data(), X.data(), px, nullptr, nullptr, nullptr)) return -1.0;
    return (Eigen::Vector2d(px[0], px[1]) - views[view].features.keypoints[keypoint]).norm();
  }
  double ErrorIn(int view, const Eigen::Vector3d& X, int keypoint) const { return ErrorAt(PoseOf(view), view, X, keypoint); }

  Eigen::Vector3d PointOf(int point) const { return Eigen::Map<const Eigen::Vector3d>(solver.problem().values(points[point].var)); }

  // A point has at most one observation per image.
  bool Sees(int point, int image) const {
    for (const FeatureRef& obs : points[point].observations) {
      if (obs.image == image) return true;
    }
    return false;
  }

  // (keypoint, point) for the view's keypoints whose tracks already have a point.
  std::vector<std::pair<int, int>> PointCorrespondences(int view) const {
    std::vector<std::pair<int, int>> corr;
    const View& v = views[view];
    for (size_t k = 0; k < v.features.keypoints.size(); ++k) {
      const auto it = track_of.find(Key(view, static_cast<int>(k)));
      if (it == track_of.end()) continue;
      int point = -1;
      for (const FeatureRef& f : tracks.tracks[it->second].features) {
        if (views[f.image].point_of[f.feature] >= 0) point = views[f.image].point_of[f.feature];
      }
      if (point >= 0) corr.emplace_back(static_cast<int>(k), point);
    }
    return corr;
  }

  // Observations in a just registered view of the points it reprojects well.
  void ObservePoints(int view, const std::vector<std::pair<int, int>>& corr) {
    for (const auto& [k, point] : corr) {
      if (Sees(point, view) || views[view].point_of[k] >= 0) continue;
      const double e = ErrorIn(view, PointOf(point), k);
      if (e >= 0.0 && e <= o.max_error_px) AddObservation(point, view, k);
    }
  }

  // Median triangulation angle of two views' verified matches under the given
  // poses, over the matches that triangulate in front of both (counted in
  // *in_front); 0 with none.
  double MedianParallax(int a, int b, const Vector6d& pa, const Vector6d& pb, const FeatureMatches& inliers,
                        int* in_front) {
    std::vector<double> angles;
    const Eigen::Vector3d ca = CentreOf(pa.data()), cb = CentreOf(pb.data());
    for (const auto& [i, j] : inliers) {
      Eigen::Vector3d X;
      if (!TriangulateLinear({pa.data(), pb.data()}, {RaysOf(a)[i], RaysOf(b)[j]}, &X)) continue;
      const Eigen::Vector3d Xa = RotationOf(pa.data()) * X + pa.tail<3>();
      const Eigen::Vector3d Xb = RotationOf(pb.data()) * X + pb.tail<3>();
      if (Xa.z() <= 0.0 || Xb.z() <= 0.0) continue;
      angles.push_back(MaxAngle({ca, cb}, X));
    }
    *in_front = static_cast<int>(angles.size());
    if (angles.empty()) return 0.0;
    std::nth_element(angles.begin(), angles.begin() + angles.size() / 2, angles.end());
    return angles[angles.size() / 2];
  }

  void Register(int view, const Vector6d& pose) {
    View& v = views[view];
    Camera& cam = cameras[v.camera];
    if (cam.var < 0) {
      const PinholeIntrinsics& K = cam.calibration.intrinsics;
      switch (o.refine_intrinsics) {
        case IntrinsicsRefinement::kNone:
          cam.var = solver.AddVariable(Manifold::kEuclidean, VariableRole::kCamera, K.data(), kPinholeIntrinsicsDim);
          solver.SetConstant(cam.var, true);
          break;
        case IntrinsicsRefinement::kFocal:
          cam.var = solver.AddVariable(Manifold::kEuclidean, VariableRole::kCamera, K.data(), 1);
          break;
        case IntrinsicsRefinement::kFocalRadial: {
          const double fk[2] = {K[0], K[4]};
          cam.var = solver.AddVariable(Manifold::kEuclidean, VariableRole::kCamera, fk, 2);
          break;
        }
      }
    }
    v.pose_var = solver.AddVariable(Manifold::kSe3, VariableRole::kPose, pose.data(), 6);
    if (!initialized) solver.SetConstant(v.pose_var, true);  // the gauge: the first view.
    v.registered = true;
  }

  // New points from tracks with two or more registered views, and new
  // observations of existing points in registered views.
  void ExtendTracks() {
    for (const Track& track : tracks.tracks) {
      int point = -1;
      bool conflict = false;
      for (const FeatureRef& f : track.features) {
        const int p = views[f.image].point_of[f.feature];
        if (p >= 0 && point >= 0 && p != point) conflict = true;
        if (p >= 0) point = p;
      }
      if (conflict) continue;
      if (point >= 0) {
        const Eigen::Vector3d X = PointOf(point);
        for (const FeatureRef& f : track.features) {
          if (!views[f.image].registered || views[f.image].point_of[f.feature] >= 0 || Sees(point, f.image)) continue;
          const double e = ErrorIn(f.image, X, f.feature);
          if (e >= 0.0 && e <= o.max_error_px) AddObservation(point, f.image, f.feature);
        }
        continue;
      }
      std::vector<FeatureRef> obs;
      std::vector<const double*> poses;
      std::vector<Eigen::Vector2d> rays;
      for (const FeatureRef& f : track.features) {
        if (!views[f.image].registered) continue;
        obs.push_back(f);
        poses.push_back(PoseOf(f.image));
        rays.push_back(RaysOf(f.image)[f.feature]);
      }
      if (obs.size() < 2) continue;
      Eigen::Vector3d X;
      if (!TriangulateLinear(poses, rays, &X)) continue;
      std::vector<FeatureRef> good;
      std::vector<Eigen::Vector3d> centres;
      for (const FeatureRef& f : obs) {
        const double e = ErrorIn(f.image, X, f.feature);
        if (e >= 0.0 && e <= o.max_error_px) good.push_back(f), centres.push_back(CentreOf(PoseOf(f.image)));
      }
      if (good.size() < 2 || MaxAngle(centres, X) < o.min_angle_deg * kDegToRad) continue;
      Point p;
      p.var = solver.AddVariable(Manifold::kEuclidean, VariableRole::kPoint, X.data(), 3);
      p.rgb = views[good[0].image].features.colors[good[0].feature];
      points.push_back(p);
      for (const FeatureRef& f : good) AddObservation(static_cast<int>(points.size()) - 1, f.image, f.feature);
    }
  }

  // The first pair: the verified pair with most inliers whose two-view
  // triangulation has enough parallax and enough points in front.
  bool TryInitialize() {
    std::vector<const Pair*> order;
    for (const Pair& p : pairs) {
      if (p.geometry.model == TwoViewGeometry::Model::kEssential &&
          static_cast<int>(p.geometry.inliers.size()) >= o.init_min_inliers) {
        order.push_back(&p);
      }
    }
    std::stable_sort(order.begin(), order.end(), [](const Pair* x, const Pair* y) {
      return x->geometry.inliers.size() > y->geometry.inliers.size();
    });
    for (const Pair* pair : order) {
      Vector6d pa = Vector6d::Zero(), pb;
      pb.head<3>() = RotationMatrixToAngleAxis(pair->geometry.R);
      pb.tail<3>() = pair->geometry.t;
      int in_front = 0;
      const double parallax = MedianParallax(pair->a, pair->b, pa, pb, pair->geometry.inliers, &in_front);
      if (in_front < o.init_min_inliers / 2 || parallax < o.init_min_angle_deg * kDegToRad) continue;
      Register(pair->a, pa);
      initialized = true;
      Register(pair->b, pb);
      // The scale: the pair's unit baseline, held (the first view is constant).
      solver.AddFactor(std::make_unique<CentreDistanceFactor>(views[pair->b].pose_var, Eigen::Vector3d::Zero(), 1.0,
                                                              100.0));
      ExtendTracks();
      return true;
    }
    return false;
  }

  // PnP RANSAC against the points that this view's tracks already have.
  // `why` (optional) says how many correspondences and inliers there were.
  bool TryRegister(int view, std::string* why = nullptr) {
    const View& v = views[view];
    const std::vector<std::pair<int, int>> corr = PointCorrespondences(view);
    const int fewest = std::min(o.pnp_min_inliers, o.pnp_min_confirmed_inliers);
    if (static_cast<int>(corr.size()) < fewest) {
      if (why != nullptr) *why = std::to_string(corr.size()) + " 2D-3D correspondences, fewer than " + std::to_string(fewest);
      return false;
    }
    std::vector<cv::Point3d> object;
    std::vector<cv::Point2d> image;
    for (const auto& [k, point] : corr) {
      const Eigen::Vector3d X = PointOf(point);
      object.emplace_back(X[0], X[1], X[2]);
      image.emplace_back(v.features.keypoints[k].x(), v.features.keypoints[k].y());
    }
    const PinholeIntrinsics K = IntrinsicsOf(view);
    const cv::Mat Km = (cv::Mat_<double>(3, 3) << K[0], 0, K[2], 0, K[1], K[3], 0, 0, 1);
    const cv::Mat D = (cv::Mat_<double>(1, 5) << K[4], K[5], K[6], K[7], K[8]);
    cv::Mat rvec, tvec;
    std::vector<int> inliers;
    bool ok = false;
    try {
      ok = cv::solvePnPRansac(object, image, Km, D, rvec, tvec, false, 1000, static_cast<float>(o.max_error_px),
                              0.9999, inliers, cv::SOLVEPNP_EPNP);
    } catch (const cv::Exception&) {
      ok = false;
    }
    Vector6d pose;
    for (int r = 0; r < 3; ++r) pose[r] = ok ? rvec.at<double>(r) : 0.0, pose[3 + r] = ok ? tvec.at<double>(r) : 0.0;
    ok = ok && pose.allFinite();
    const int n = ok ? static_cast<int>(inliers.size()) : 0;
    // Fewer inliers do when an essential matrix with a registered view
    // gives the same rotation: two independent witnesses.
    const int confirmed_by =
        n < o.pnp_min_inliers && n >= o.pnp_min_confirmed_inliers ? RotationConfirmedBy(view, RotationOf(pose.data())) : -1;
    if (n < o.pnp_min_inliers && confirmed_by < 0) {
      if (why != nullptr) {
        *why = std::to_string(corr.size()) + " 2D-3D correspondences, " + std::to_string(n) + " PnP inliers (at least " +
               std::to_string(o.pnp_min_inliers) + " needed, or " + std::to_string(o.pnp_min_confirmed_inliers) +
               " with a rotation that an essential matrix confirms)";
      }
      return false;
    }
    if (why != nullptr) {
      *why = "registered by PnP (" + std::to_string(n) + " inliers" +
             (confirmed_by >= 0 ? ", rotation confirmed by the essential matrix with view " + std::to_string(confirmed_by) : "") +
             ")";
    }
    Register(view, pose);
    std::vector<std::pair<int, int>> kept;
    for (int i : inliers) kept.push_back(corr[i]);
    ObservePoints(view, kept);
    ExtendTracks();
    return true;
  }

  // A registered view whose verified essential matrix (enough inliers) with
  // this one gives the rotation R (cam_from_world) too; -1 if none.
  int RotationConfirmedBy(int view, const Eigen::Matrix3d& R) const {
    for (const Pair& p : pairs) {
      if (p.a != view && p.b != view) continue;
      const int other = p.a == view ? p.b : p.a;
      if (!views[other].registered || p.geometry.model != TwoViewGeometry::Model::kEssential ||
          static_cast<int>(p.geometry.inliers.size()) < o.init_min_inliers) {
        continue;
      }
      const Eigen::Matrix3d R_rel = p.b == view ? p.geometry.R : Eigen::Matrix3d(p.geometry.R.transpose());
      const Eigen::Matrix3d expected = R_rel * RotationOf(PoseOf(other));
      if (Eigen::AngleAxisd(R * expected.transpose()).angle() < kMaxConfirmedRotationErrorDeg * kDegToRad) return other;
    }
    return -1;
  }

  // A view that sees too few points for PnP (a turn, new ground) but shares
  // a well-verified essential matrix, with enough parallax, with a
  // registered view takes that relative pose. Its baseline's length comes
  // from the points it does see where they agree on one (a 1-D consensus),
  // else from the partner's distance to its nearest registered view, as in
  // a steadily moving sequence; RISE then refines it with the rest.
  bool TryRegisterRelative(int view, std::string* why = nullptr) {
    if (!o.relative_registration) return false;
    std::vector<const Pair*> candidates;
    for (const Pair& p : pairs) {
      if (p.a != view && p.b != view) continue;
      const int other = p.a == view ? p.b : p.a;
      if (views[other].registered && p.geometry.model == TwoViewGeometry::Model::kEssential &&
          static_cast<int>(p.geometry.inliers.size()) >= o.init_min_inliers) {
        candidates.push_back(&p);
      }
    }
    if (candidates.empty()) {
      if (why != nullptr) *why += "; no registered view shares " + std::to_string(o.init_min_inliers) + " verified matches";
      return false;
    }
    std::stable_sort(candidates.begin(), candidates.end(), [](const Pair* x, const Pair* y) {
      return x->geometry.inliers.size() > y->geometry.inliers.size();
    });
    for (const Pair* pair : candidates) {
      if (RegisterRelativeTo(view, *pair, why)) return true;
    }
    return false;
  }

  bool RegisterRelativeTo(int view, const Pair& pair, std::string* why) {
    const int partner = pair.a == view ? pair.b : pair.a;
    // Verified again under the current intrinsics, which RISE may have refined.
    CameraCalibration ka = cameras[views[pair.a].camera].calibration, kb = cameras[views[pair.b].camera].calibration;
    ka.intrinsics = IntrinsicsOf(pair.a);
    kb.intrinsics = IntrinsicsOf(pair.b);
    const TwoViewGeometry g = VerifyMatches(views[pair.a].features, views[pair.b].features, pair.geometry.inliers,
                                            &ka, &kb, o.verify);
    if (g.model != TwoViewGeometry::Model::kEssential || static_cast<int>(g.inliers.size()) < o.init_min_inliers) {
      if (why != nullptr) *why += "; its essential matrix with view " + std::to_string(partner) + " does not hold";
      return false;
    }
    // view_from_partner, unit baseline.
    Eigen::Matrix3d R = g.R;
    Eigen::Vector3d t = g.t;
    if (pair.a == view) R = g.R.transpose(), t = -g.R.transpose() * g.t;
    const double* pp = PoseOf(partner);
    const Eigen::Matrix3d Rp = RotationOf(pp);
    const Eigen::Vector3d tp(pp[3], pp[4], pp[5]);
    auto pose_at = [&](double s) {
      Vector6d pose;
      pose.head<3>() = RotationMatrixToAngleAxis(R * Rp);
      pose.tail<3>() = R * tp + s * t;
      return pose;
    };
    Vector6d unit_a = Vector6d::Zero(), unit_b;
    unit_b.head<3>() = RotationMatrixToAngleAxis(g.R);
    unit_b.tail<3>() = g.t;
    int in_front = 0;
    const double parallax = MedianParallax(pair.a, pair.b, unit_a, unit_b, g.inliers, &in_front);
    if (in_front < o.init_min_inliers / 2 || parallax < o.min_angle_deg * kDegToRad) {
      if (why != nullptr) {
        *why += "; too little parallax with view " + std::to_string(partner) + " (median " +
                std::to_string(parallax / kDegToRad) + " degrees)";
      }
      return false;
    }
    // Each point seen fixes s by its ray: u x (R P + s t) = 0.
    const std::vector<std::pair<int, int>> corr = PointCorrespondences(view);
    std::vector<double> scales;
    for (const auto& [k, point] : corr) {
      const Eigen::Vector3d u(RaysOf(view)[k].x(), RaysOf(view)[k].y(), 1.0);
      const Eigen::Vector3d a = u.cross(R * (Rp * PointOf(point) + tp)), b = u.cross(t);
      if (b.squaredNorm() > 0.0) scales.push_back(-a.dot(b) / b.squaredNorm());
    }
    // Support for s: the points that fit at s but not at s / 2 or 2 s (far
    // ones fit any baseline, and say nothing of it).
    auto fits = [&](const Vector6d& pose, int k, int point) {
      const double e = ErrorAt(pose.data(), view, PointOf(point), k);
      return e >= 0.0 && e <= o.max_error_px;
    };
    double scale = 0.0;
    int support = 0;
    for (double s : scales) {
      if (!(s > 0.0)) continue;
      const Vector6d pose = pose_at(s), half = pose_at(0.5 * s), twice = pose_at(2.0 * s);
      int n = 0;
      for (const auto& [k, point] : corr) n += fits(pose, k, point) && !(fits(half, k, point) && fits(twice, k, point));
      if (n > support) support = n, scale = s;
    }
    std::string scale_from = "from " + std::to_string(support) + " near points";
    if (support < kMinScaleSupport) {
      double nearest = 0.0;
      const Eigen::Vector3d cp = CentreOf(pp);
      for (size_t w = 0; w < views.size(); ++w) {
        if (static_cast<int>(w) == partner || !views[w].registered) continue;
        const double d = (CentreOf(PoseOf(static_cast<int>(w))) - cp).norm();
        if (d > 0.0 && (nearest == 0.0 || d < nearest)) nearest = d;
      }
      if (!(nearest > 0.0)) return false;
      scale = nearest;
      scale_from = "from view " + std::to_string(partner) + "'s baseline";
    }
    Register(view, pose_at(scale));
    ObservePoints(view, corr);
    ExtendTracks();
    if (why != nullptr) {
      *why = "registered by its essential matrix with view " + std::to_string(partner) + ", scale " + scale_from;
    }
    return true;
  }

  // Moves each estimated point that, or one of whose views, moved since the
  // last pass, and that fits badly, to its refined triangulation where that
  // halves its objective (see OnlineRunOptions::retriangulate); only before
  // new variables are staged. Returns how many moved.
  int Retriangulate() {
    const Problem& problem = solver.problem();
    for (size_t v = 0; v < views.size(); ++v) {
      if (views[v].registered) RaysOf(static_cast<int>(v));  // fill the cache: the pass below only reads it.
    }
    std::vector<int> candidates;
    for (size_t i = 0; i < points.size(); ++i) {
      const Point& p = points[i];
      bool visit = retriangulated_through < 0 || solver.last_moved(p.var) > retriangulated_through;
      for (const FeatureRef& f : p.observations) {
        visit = visit || solver.last_moved(views[f.image].pose_var) > retriangulated_through;
      }
      if (!visit) continue;
      double objective = 0.0;
      for (int f : problem.factors_of(p.var)) objective += solver.factor_objective(f);
      const double count = static_cast<double>(problem.factors_of(p.var).size());
      if (count > 0.0 && objective > o.retriangulate_min_objective * count) candidates.push_back(static_cast<int>(i));
    }
    // One snapshot for every thread: each writes only its own point's slots.
    snapshot.assign(problem.parameters().begin(), problem.parameters().end());
    std::vector<char> move(candidates.size(), 0);
    ParallelFor(static_cast<int>(candidates.size()), o.incremental.num_threads, [&](int begin, int end, int) {
      std::vector<const double*> poses;
      std::vector<Eigen::Vector2d> rays;
      for (int c = begin; c < end; ++c) {
        const Point& p = points[candidates[c]];
        poses.clear(), rays.clear();
        for (const FeatureRef& f : p.observations) {
          poses.push_back(PoseOf(f.image));
          rays.push_back(views[f.image].rays[f.feature]);
        }
        Eigen::Vector3d X;
        move[c] = TriangulateLinear(poses, rays, &X) &&
                  ProposeMove(problem, p.var, X.data(), &snapshot, o.retriangulate_min_gain);
      }
    });
    int moved = 0;
    for (size_t c = 0; c < candidates.size(); ++c) {
      if (!move[c]) continue;
      const int var = points[candidates[c]].var;
      solver.SetValues(var, snapshot.data() + problem.parameter_offset(var));
      ++moved;
    }
    retriangulated_through = static_cast<int>(solver.updates().size());
    return moved;
  }

  double RmsError() const {
    double ss = 0.0;
    int n = 0;
    for (const FactorInfo& f : factors) {
      const double e = ErrorIn(f.image, PointOf(f.point), f.keypoint);
      if (e >= 0.0) ss += e * e, ++n;
    }
    return n > 0 ? std::sqrt(ss / n) : 0.0;
  }

  void Fill(SfmViewReport* r) const {
    r->registered_views = 0;
    for (const View& v : views) r->registered_views += v.registered ? 1 : 0;
    r->points = static_cast<int>(points.size());
    r->observations = static_cast<int>(factors.size());
    r->rms_px = RmsError();
  }
};

IncrementalSfm::IncrementalSfm(const SfmOptions& options) : state_(std::make_unique<State>(options)) {
  const Status s = options.Validate();
  RISE_CHECK(s.ok()) << s.message();
}

IncrementalSfm::~IncrementalSfm() = default;

void IncrementalSfm::SetCalibration(const CameraCalibration& calibration) {
  RISE_CHECK(state_->views.empty()) << "IncrementalSfm::SetCalibration after the first view";
  state_->have_calibration = true;
  state_->calibration = calibration;
}

SfmViewReport IncrementalSfm::SkipView(const std::string& name, const std::string& reason) {
  State& st = *state_;
  SfmViewReport r;
  r.view = static_cast<int>(st.views.size());
  r.name = name;
  r.skipped = true;
  r.message = reason;
  State::View v;
  v.name = name;
  st.views.push_back(std::move(v));
  st.Fill(&r);
  return r;
}

SfmViewReport IncrementalSfm::AddView(const std::string& name, const cv::Mat& image) {
  Timer t_features;
  Result<ViewFeatures> features = DetectFeatures(image, state_->o.features);
  return AddView(name, std::move(features), t_features.ElapsedSeconds());
}

SfmViewReport IncrementalSfm::AddView(const std::string& name, Result<ViewFeatures> features, double features_time_s,
                                      double exif_focal_px) {
  State& st = *state_;
  if (!features.ok()) return SkipView(name, features.status().message());
  std::string error;
  const int camera = st.CameraFor(features->width, features->height, exif_focal_px, &error);
  if (camera < 0) return SkipView(name, error);
  if (features->keypoints.size() < 8) return SkipView(name, "too few features (" + std::to_string(features->keypoints.size()) + ")");

  const int view = static_cast<int>(st.views.size());
  {
    State::View v;
    v.name = name;
    v.usable = true;
    v.features = std::move(*features);
    v.index = std::make_unique<FeatureIndex>(v.features);
    v.camera = camera;
    v.point_of.assign(v.features.keypoints.size(), -1);
    st.views.push_back(std::move(v));
  }
  SfmViewReport r;
  r.view = view;
  r.name = name;
  r.features = static_cast<int>(st.views[view].features.keypoints.size());
  r.time_features_s = features_time_s;

  Timer t_matching;
  int matched = 0;
  for (int prev = view - 1; prev >= 0 && matched < st.o.window; --prev) {
    if (!st.views[prev].usable) continue;
    ++matched;
    const FeatureMatches m = MatchFeatures(st.views[prev].features, *st.views[prev].index, st.views[view].features,
                                           *st.views[view].index, st.o.matching);
    CameraCalibration ka = st.cameras[st.views[prev].camera].calibration, kb = st.cameras[camera].calibration;
    ka.intrinsics = st.IntrinsicsOf(prev);
    kb.intrinsics = st.CameraIntrinsics(camera);
    TwoViewGeometry g = VerifyMatches(st.views[prev].features, st.views[view].features, m, &ka, &kb, st.o.verify);
    if (g.model == TwoViewGeometry::Model::kNone) continue;
    r.matches += static_cast<int>(g.inliers.size());
    st.builder.AddMatches(prev, view, g.inliers);
    st.pairs.push_back({prev, view, std::move(g)});
  }
  st.RebuildTracks();
  r.time_matching_s = t_matching.ElapsedSeconds();

  if (st.solver.failed()) {
    r.message = "not registered: the solver stopped (" + st.solver.summary().message + ")";
    st.Fill(&r);
    return r;
  }
  Timer t_reg;
  if (st.initialized && st.o.retriangulate) st.Retriangulate();
  bool staged = false;
  if (!st.initialized) {
    if (st.TryInitialize()) {
      staged = true;
      r.registered = st.views[view].registered;
      r.message = "initial pair";
      for (int v = 0; v < view; ++v) {
        if (st.views[v].registered) r.message += " with view " + std::to_string(v);
      }
    } else {
      r.message = "waiting for an initial pair (enough inliers and parallax)";
    }
  } else if (std::string why; st.TryRegister(view, &why)) {
    staged = true;
    r.registered = true;
    r.message = why;
  } else if (st.TryRegisterRelative(view, &why)) {
    staged = true;
    r.registered = true;
    r.message = why;
  } else {
    r.message = "not registered (" + why + "); retried after later views";
  }
  if (staged) {
    // Earlier views that failed may register against the new points; by
    // PnP first, and by a relative pose only when no view can.
    auto retry = [&](int v) {
      if (v == view) {
        r.registered = true;
      } else {
        r.late.push_back(v);
      }
    };
    for (bool again = true; again;) {
      again = false;
      for (int v = 0; v <= view; ++v) {
        if (st.views[v].usable && !st.views[v].registered && st.TryRegister(v)) retry(v), again = true;
      }
      for (int v = 0; v <= view && !again; ++v) {
        if (st.views[v].usable && !st.views[v].registered && st.TryRegisterRelative(v)) retry(v), again = true;
      }
    }
  }
  r.time_registration_s = t_reg.ElapsedSeconds();
  if (staged) {
    r.update = st.solver.Update();
    r.time_update_s = r.update.time_s;
    if (r.update.failed) r.message += "; RISE update failed: " + r.update.message;
  }
  st.Fill(&r);
  return r;
}

Summary IncrementalSfm::Finish() {
  State& st = *state_;
  if (!st.initialized || st.solver.failed()) return st.solver.summary();
  // Rounds of batch dog-leg iterations (Schur, the batch stopping rules),
  // re-triangulating between rounds until that moves nothing.
  DogLegOptions final_options;
  final_options.settings.num_threads = st.o.incremental.num_threads;
  final_options.settings.stop.max_iterations = st.o.final_relinearizations;
  final_options.settings.stop.function_tolerance = 1e-6;
  final_options.settings.regularization = 1e-8;
  if (st.o.retriangulate) st.Retriangulate();
  const RefinementRounds rounds =
      RefineInRounds(&st.solver, final_options, 5,
                     st.o.retriangulate ? std::function<int()>([&st] { return st.Retriangulate(); }) : nullptr);
  Summary summary = st.solver.summary();
  if (rounds.converged) summary.termination = TerminationType::kConverged;
  if (st.o.final_batch) {
    SfmReconstruction rec = Reconstruction();
    Problem problem;
    std::vector<int> cam_var(rec.cameras.size()), pose_var(rec.images.size(), -1);
    for (size_t c = 0; c < rec.cameras.size(); ++c) {
      cam_var[c] = problem.AddVariable(Manifold::kEuclidean, VariableRole::kCamera, rec.cameras[c].intrinsics.data(),
                                       kPinholeIntrinsicsDim);
      problem.SetConstant(cam_var[c], true);
    }
    bool gauge = false;
    for (size_t i = 0; i < rec.images.size(); ++i) {
      if (!rec.images[i].registered) continue;
      pose_var[i] = problem.AddVariable(Manifold::kSe3, VariableRole::kPose, rec.images[i].cam_from_world.data(), 6);
      if (!gauge) problem.SetConstant(pose_var[i], true), gauge = true;
    }
    std::vector<int> point_var(rec.points.size());
    for (size_t p = 0; p < rec.points.size(); ++p) {
      point_var[p] = problem.AddVariable(Manifold::kEuclidean, VariableRole::kPoint, rec.points[p].X.data(), 3);
      for (const SfmReconstruction::Observation& ob : rec.points[p].observations) {
        problem.AddFactor(std::make_unique<PinholeReprojectionFactor>(pose_var[ob.image], cam_var[rec.images[ob.image].camera],
                                                                      point_var[p], rec.images[ob.image].keypoints[ob.keypoint]),
                          st.o.kernel);
      }
    }
    DogLegOptions dl;
    const Summary batch = SolveDogLeg(dl, &problem);
    if (batch.IsSolutionUsable()) {
      for (size_t i = 0; i < rec.images.size(); ++i) {
        if (pose_var[i] >= 0) std::copy_n(problem.values(pose_var[i]), 6, rec.images[i].cam_from_world.data());
      }
      for (size_t p = 0; p < rec.points.size(); ++p) std::copy_n(problem.values(point_var[p]), 3, rec.points[p].X.data());
      for (SfmReconstruction::Point& p : rec.points) {
        for (SfmReconstruction::Observation& ob : p.observations) {
          double px[2];
          const SfmReconstruction::Image& im = rec.images[ob.image];
          ob.error_px = ProjectPinholeRadTan(im.cam_from_world.data(), rec.cameras[im.camera].intrinsics.data(), p.X.data(),
                                             px, nullptr, nullptr, nullptr)
                            ? (Eigen::Vector2d(px[0], px[1]) - im.keypoints[ob.keypoint]).norm()
                            : -1.0;
        }
      }
      st.polished_result = std::move(rec);
      st.polished = true;
      summary.message += "; batch dog-leg polish: " + batch.BriefReport();
    } else {
      summary.warnings.push_back("batch dog-leg polish failed (" + batch.message + "); the RISE estimate is kept");
    }
  }
  return summary;
}

SfmReconstruction IncrementalSfm::Reconstruction() const {
  const State& st = *state_;
  if (st.polished) return st.polished_result;
  SfmReconstruction rec;
  for (const State::Camera& c : st.cameras) {
    SfmReconstruction::Camera out;
    out.intrinsics = st.CameraIntrinsics(static_cast<int>(&c - st.cameras.data()));
    out.width = c.calibration.image_width;
    out.height = c.calibration.image_height;
    rec.cameras.push_back(out);
  }
  for (const State::View& v : st.views) {
    SfmReconstruction::Image im;
    im.name = v.name;
    im.camera = std::max(v.camera, 0);
    im.registered = v.registered;
    if (v.registered) im.cam_from_world = Eigen::Map<const Vector6d>(st.solver.problem().values(v.pose_var));
    im.keypoints = v.features.keypoints;
    rec.images.push_back(std::move(im));
  }
  for (const State::Point& p : st.points) {
    SfmReconstruction::Point out;
    out.X = Eigen::Map<const Eigen::Vector3d>(st.solver.problem().values(p.var));
    out.rgb = p.rgb;
    for (const FeatureRef& f : p.observations) {
      const double e = st.ErrorIn(f.image, out.X, f.feature);
      if (e >= 0.0 && e <= st.o.max_error_px) out.observations.push_back({f.image, f.feature, e});
    }
    if (out.observations.size() >= 2) rec.points.push_back(std::move(out));
  }
  return rec;
}

int IncrementalSfm::num_registered() const {
  int n = 0;
  for (const State::View& v : state_->views) n += v.registered ? 1 : 0;
  return n;
}

bool IncrementalSfm::initialized() const { return state_->initialized; }

const SfmOptions& IncrementalSfm::options() const { return state_->o; }

const IncrementalSolver& IncrementalSfm::solver() const { return state_->solver; }

}  // namespace rise
