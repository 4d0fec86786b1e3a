// SPDX-License-Identifier: BSD-3-Clause
#include "registration.h"

#include <algorithm>
#include <memory>
#include <utility>

#include <Eigen/Dense>
#include <opencv2/calib3d.hpp>

#include "rise/core/so3.h"
#include "rise/model/se3_factors.h"

#include "geometry.h"

namespace rise::internal {
namespace {

// A registered view whose verified essential matrix (enough inliers) with
// this one gives the rotation R (cam_from_world) too; -1 if none.
int RotationConfirmedBy(
    int view, const Eigen::Matrix3d& R, const std::vector<ViewPair>& pairs, const SfmOptions& o, const Scene& scene) {
  for (const ViewPair* p : EssentialPairsWithRegistered(pairs, scene, view, o.init_min_inliers)) {
    const int other = PartnerOf(*p, view);
    const Eigen::Matrix3d R_rel = p->b == view ? p->geometry.R : Eigen::Matrix3d(p->geometry.R.transpose());
    const Eigen::Matrix3d expected = R_rel * RotationOf(scene.PoseOf(other));
    if (Eigen::AngleAxisd(R * expected.transpose()).angle() < kMaxConfirmedRotationErrorDeg * kDegToRad) return other;
  }
  return -1;
}

// RegisterRelative with one partner: kNone, or why not with this one.
PartnerFailure RegisterRelativeTo(
    int view, const ViewPair& pair, const SfmOptions& o, Scene* scene, RelativeRegistration* result) {
  const int partner = PartnerOf(pair, view);
  const TwoViewGeometry g = VerifyAgain(pair, o.verify, *scene);
  if (g.model != TwoViewGeometry::Model::kEssential || static_cast<int>(g.inliers.size()) < o.init_min_inliers) {
    return {RegistrationFailure::kEssentialDoesNotHold, partner};
  }
  // view_from_partner, unit baseline.
  Eigen::Matrix3d R = g.R;
  Eigen::Vector3d t = g.t;
  if (pair.a == view) R = g.R.transpose(), t = -g.R.transpose() * g.t;
  const double* pp = scene->PoseOf(partner);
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
  const double parallax = MedianParallax(pair.a, pair.b, unit_a, unit_b, g.inliers, scene, &in_front);
  if (in_front < o.init_min_inliers / 2 || parallax < o.relative_min_angle_deg * kDegToRad) {
    return {RegistrationFailure::kTooLittleParallax, partner, parallax};
  }
  // Each point seen fixes s by its ray: u x (R P + s t) = 0.
  const std::vector<std::pair<int, int>> corr = scene->PointCorrespondences(view);
  std::vector<double> scales;
  for (const auto& [k, point] : corr) {
    const Eigen::Vector3d u(scene->RaysOf(view)[k].x(), scene->RaysOf(view)[k].y(), 1.0);
    const Eigen::Vector3d a = u.cross(R * (Rp * scene->PointOf(point) + tp)), b = u.cross(t);
    if (b.squaredNorm() > 0.0) scales.push_back(-a.dot(b) / b.squaredNorm());
  }
  // Support for s: the points that fit at s but not at s / 2 or 2 s (far
  // ones fit any baseline, and say nothing of it).
  auto fits = [&](const Vector6d& pose, int k, int point) {
    const double e = scene->ErrorAt(pose.data(), view, scene->PointOf(point), k);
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
  BaselineSource baseline = BaselineSource::kNearPoints;
  if (support < kMinScaleSupport) {
    double nearest = 0.0;
    const Eigen::Vector3d cp = CentreOf(pp);
    for (size_t w = 0; w < scene->views.size(); ++w) {
      if (static_cast<int>(w) == partner || !scene->views[w].registered) continue;
      const double d = (CentreOf(scene->PoseOf(static_cast<int>(w))) - cp).norm();
      if (d > 0.0 && (nearest == 0.0 || d < nearest)) nearest = d;
    }
    if (!(nearest > 0.0)) return {RegistrationFailure::kNoBaseline, partner};
    scale = nearest;
    baseline = BaselineSource::kPartnerBaseline;
  }
  scene->AddPose(view, pose_at(scale), /*gauge=*/false);
  scene->ObservePoints(view, corr);
  scene->ContinueTracks(view);
  scene->ExtendTracks(view, /*create_points=*/true);
  result->partner = partner;
  result->baseline = baseline;
  result->support = support;
  return {RegistrationFailure::kNone, partner};
}

}  // namespace

InitialPair InitializeFromBestPair(const std::vector<ViewPair>& pairs, const SfmOptions& options, Scene* scene) {
  const SfmOptions& o = options;
  std::vector<const ViewPair*> order;
  for (const ViewPair& p : pairs) {
    if (p.geometry.model == TwoViewGeometry::Model::kEssential &&
        static_cast<int>(p.geometry.inliers.size()) >= o.init_min_inliers) {
      order.push_back(&p);
    }
  }
  std::stable_sort(order.begin(), order.end(), [](const ViewPair* x, const ViewPair* y) {
    return x->geometry.inliers.size() > y->geometry.inliers.size();
  });
  for (const ViewPair* pair : order) {
    Vector6d pa = Vector6d::Zero(), pb;
    pb.head<3>() = RotationMatrixToAngleAxis(pair->geometry.R);
    pb.tail<3>() = pair->geometry.t;
    int in_front = 0;
    const double parallax = MedianParallax(pair->a, pair->b, pa, pb, pair->geometry.inliers, scene, &in_front);
    if (in_front < o.init_min_inliers / 2 || parallax < o.init_min_angle_deg * kDegToRad) continue;
    scene->AddPose(pair->a, pa, /*gauge=*/true);
    scene->AddPose(pair->b, pb, /*gauge=*/false);
    // The scale: the pair's unit baseline, held (the first view is constant).
    scene->solver.AddFactor(
        std::make_unique<CentreDistanceFactor>(scene->views[pair->b].pose_var, Eigen::Vector3d::Zero(), 1.0, 100.0));
    scene->ExtendTracks(/*new_view=*/-1, /*create_points=*/true);
    InitialPair found;
    found.found = true;
    found.a = pair->a;
    found.b = pair->b;
    return found;
  }
  return InitialPair();
}

PnpRegistration RegisterByPnp(int view, const std::vector<ViewPair>& pairs, const SfmOptions& options, Scene* scene) {
  const SfmOptions& o = options;
  PnpRegistration result;
  result.min_inliers = o.pnp_min_inliers;
  result.min_confirmed_inliers = o.pnp_min_confirmed_inliers;
  const View& v = scene->views[view];
  const std::vector<std::pair<int, int>> corr = scene->PointCorrespondences(view);
  result.correspondences = static_cast<int>(corr.size());
  const int fewest = std::min(o.pnp_min_inliers, o.pnp_min_confirmed_inliers);
  if (static_cast<int>(corr.size()) < fewest) {
    result.failure = RegistrationFailure::kTooFewCorrespondences;
    return result;
  }
  std::vector<cv::Point3d> object;
  std::vector<cv::Point2d> image;
  for (const auto& [k, point] : corr) {
    const Eigen::Vector3d X = scene->PointOf(point);
    object.emplace_back(X[0], X[1], X[2]);
    image.emplace_back(v.features.keypoints[k].x(), v.features.keypoints[k].y());
  }
  const PinholeIntrinsics K = scene->IntrinsicsOf(view);
  const cv::Mat Km = (cv::Mat_<double>(3, 3) << K[0], 0, K[2], 0, K[1], K[3], 0, 0, 1);
  const cv::Mat D = (cv::Mat_<double>(1, 5) << K[4], K[5], K[6], K[7], K[8]);
  cv::Mat rvec, tvec;
  std::vector<int> inliers;
  bool ok = false;
  try {
    ok = cv::solvePnPRansac(object,
                            image,
                            Km,
                            D,
                            rvec,
                            tvec,
                            false,
                            1000,
                            static_cast<float>(scene->AdmitErrorPx()),
                            0.9999,
                            inliers,
                            cv::SOLVEPNP_EPNP);
  } catch (const cv::Exception&) {
    ok = false;
  }
  Vector6d pose;
  for (int r = 0; r < 3; ++r) pose[r] = ok ? rvec.at<double>(r) : 0.0, pose[3 + r] = ok ? tvec.at<double>(r) : 0.0;
  ok = ok && pose.allFinite();
  const int n = ok ? static_cast<int>(inliers.size()) : 0;
  result.inliers = n;
  // Fewer inliers do when an essential matrix with a registered view
  // gives the same rotation: two independent witnesses.
  const int confirmed_by = n < o.pnp_min_inliers && n >= o.pnp_min_confirmed_inliers
                               ? RotationConfirmedBy(view, RotationOf(pose.data()), pairs, o, *scene)
                               : -1;
  if (n < o.pnp_min_inliers && confirmed_by < 0) {
    result.failure = RegistrationFailure::kTooFewInliers;
    return result;
  }
  result.confirmed_by = confirmed_by;
  scene->AddPose(view, pose, /*gauge=*/false);
  std::vector<std::pair<int, int>> kept;
  for (int i : inliers) kept.push_back(corr[i]);
  scene->ObservePoints(view, kept);
  scene->ContinueTracks(view);
  scene->ExtendTracks(view, /*create_points=*/true);
  return result;
}

RelativeRegistration RegisterRelative(int view,
                                      const std::vector<ViewPair>& pairs,
                                      const SfmOptions& options,
                                      Scene* scene) {
  const SfmOptions& o = options;
  RelativeRegistration result;
  if (!o.relative_registration) {
    result.failure = RegistrationFailure::kRelativeDisabled;
    return result;
  }
  std::vector<const ViewPair*> candidates = EssentialPairsWithRegistered(pairs, *scene, view, o.init_min_inliers);
  if (candidates.empty()) {
    result.failure = RegistrationFailure::kNoPartner;
    result.min_shared_inliers = o.init_min_inliers;
    return result;
  }
  std::stable_sort(candidates.begin(), candidates.end(), [](const ViewPair* x, const ViewPair* y) {
    return x->geometry.inliers.size() > y->geometry.inliers.size();
  });
  for (const ViewPair* pair : candidates) {
    const PartnerFailure attempt = RegisterRelativeTo(view, *pair, o, scene, &result);
    result.failure = attempt.failure;
    if (attempt.failure == RegistrationFailure::kNone) return result;
    result.tried.push_back(attempt);
  }
  return result;
}

std::string Message(const InitialPair& pair, int view) {
  if (!pair.found) return "waiting for an initial pair (enough inliers and parallax)";
  // The pair's views before this one, in input order (a < b): the only
  // views registered yet.
  std::string message = "initial pair";
  for (int v : {pair.a, pair.b}) {
    if (v < view) message += " with view " + std::to_string(v);
  }
  return message;
}

std::string Message(const PnpRegistration& pnp) {
  switch (pnp.failure) {
    case RegistrationFailure::kNone:
      return "registered by PnP (" + std::to_string(pnp.inliers) + " inliers" +
             (pnp.confirmed_by >= 0
                  ? ", rotation confirmed by the essential matrix with view " + std::to_string(pnp.confirmed_by)
                  : "") +
             ")";
    case RegistrationFailure::kTooFewCorrespondences:
      return std::to_string(pnp.correspondences) + " 2D-3D correspondences, fewer than " +
             std::to_string(std::min(pnp.min_inliers, pnp.min_confirmed_inliers));
    case RegistrationFailure::kTooFewInliers:
      return std::to_string(pnp.correspondences) + " 2D-3D correspondences, " + std::to_string(pnp.inliers) +
             " PnP inliers (at least " + std::to_string(pnp.min_inliers) + " needed, or " +
             std::to_string(pnp.min_confirmed_inliers) + " with a rotation that an essential matrix confirms)";
    default:
      return "";  // not a PnP outcome.
  }
}

std::string Message(const RelativeRegistration& relative) {
  if (relative.registered()) {
    return "registered by its essential matrix with view " + std::to_string(relative.partner) + ", scale " +
           (relative.baseline == BaselineSource::kNearPoints
                ? "from " + std::to_string(relative.support) + " near points"
                : "from view " + std::to_string(relative.partner) + "'s baseline");
  }
  // Why not, reason by reason; a disabled strategy, and a partner without a
  // baseline to borrow, say nothing.
  std::vector<std::string> reasons;
  if (relative.failure == RegistrationFailure::kNoPartner) {
    reasons.push_back("no registered view shares " + std::to_string(relative.min_shared_inliers) + " verified matches");
  }
  for (const PartnerFailure& f : relative.tried) {
    if (f.failure == RegistrationFailure::kEssentialDoesNotHold) {
      reasons.push_back("its essential matrix with view " + std::to_string(f.partner) + " does not hold");
    } else if (f.failure == RegistrationFailure::kTooLittleParallax) {
      reasons.push_back("too little parallax with view " + std::to_string(f.partner) + " (median " +
                        std::to_string(f.parallax_rad / kDegToRad) + " degrees)");
    }
  }
  std::string message;
  for (const std::string& r : reasons) message += (message.empty() ? "" : "; ") + r;
  return message;
}

std::string NotRegisteredMessage(const PnpRegistration& pnp, const RelativeRegistration& relative) {
  const std::string why = Message(relative);
  return "not registered (" + Message(pnp) + (why.empty() ? "" : "; " + why) + "); retried after later views";
}

}  // namespace rise::internal
