// SPDX-License-Identifier: BSD-3-Clause
#include "rise/sfm/export.h"

#include <cstdint>
#include <cmath>
#include <cstring>
#include <string>
#include <vector>

#include <Eigen/Geometry>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "rise/core/so3.h"
#include "rise/sfm/features.h"
#include "sfm/opencv_views.h"

namespace rise {
namespace {

Eigen::Matrix3d RotationOf(const Vector6d& pose) { return AngleAxisToRotationMatrix(pose.head<3>()); }

}  // namespace

ColmapModel ToColmapModel(const SfmReconstruction& rec) {
  ColmapModel model;
  for (size_t c = 0; c < rec.cameras.size(); ++c) {
    model.cameras.push_back(ColmapCameraFromPinhole(static_cast<int>(c) + 1, rec.cameras[c].intrinsics,
                                                    rec.cameras[c].width, rec.cameras[c].height));
  }
  std::vector<int> image_index(rec.views.size(), -1);
  for (size_t i = 0; i < rec.views.size(); ++i) {
    const SfmReconstruction::View& im = rec.views[i];
    if (!im.registered) continue;
    ColmapImage out;
    out.image_id = static_cast<int>(i) + 1;
    const Eigen::Quaterniond q(RotationOf(im.cam_from_world));
    out.qvec = Eigen::Vector4d(q.w(), q.x(), q.y(), q.z());
    if (out.qvec[0] < 0.0) out.qvec = -out.qvec;
    out.tvec = im.cam_from_world.tail<3>();
    out.camera_id = im.camera + 1;
    out.name = im.name;
    out.points2d.resize(im.keypoints.size());
    for (size_t k = 0; k < im.keypoints.size(); ++k) out.points2d[k].xy = im.keypoints[k] + Eigen::Vector2d(0.5, 0.5);
    image_index[i] = static_cast<int>(model.images.size());
    model.images.push_back(std::move(out));
  }
  for (size_t p = 0; p < rec.points.size(); ++p) {
    const SfmReconstruction::Point& pt = rec.points[p];
    ColmapPoint3D out;
    out.point3d_id = static_cast<int64_t>(p) + 1;
    out.xyz = pt.X;
    for (int c = 0; c < 3; ++c) out.rgb[c] = pt.rgb[c];
    double sum = 0.0;
    for (const SfmReconstruction::Observation& ob : pt.observations) {
      out.track.push_back({ob.image + 1, ob.keypoint});
      model.images[image_index[ob.image]].points2d[ob.keypoint].point3d_id = out.point3d_id;
      sum += ob.error_px;
    }
    out.error = pt.observations.empty() ? 0.0 : sum / pt.observations.size();
    model.points.push_back(std::move(out));
  }
  return model;
}

BalProblem ToBalProblem(const SfmReconstruction& rec) {
  BalProblem bal;
  const Eigen::Matrix3d flip = Eigen::Vector3d(1.0, -1.0, -1.0).asDiagonal();
  std::vector<int> camera_of(rec.views.size(), -1);
  std::vector<std::vector<Eigen::Vector2d>> rays(rec.views.size());
  for (size_t i = 0; i < rec.views.size(); ++i) {
    const SfmReconstruction::View& im = rec.views[i];
    if (!im.registered) continue;
    camera_of[i] = bal.num_cameras();
    const PinholeIntrinsics& K = rec.cameras[im.camera].intrinsics;
    const Eigen::Vector3d w = RotationMatrixToAngleAxis(flip * RotationOf(im.cam_from_world));
    const Eigen::Vector3d t = flip * im.cam_from_world.tail<3>();
    const double values[9] = {w[0], w[1], w[2], t[0], t[1], t[2], K[0], 0.0, 0.0};
    bal.cameras.insert(bal.cameras.end(), values, values + 9);
    rays[i] = UndistortToRays(im.keypoints, K);
  }
  for (size_t p = 0; p < rec.points.size(); ++p) {
    const SfmReconstruction::Point& pt = rec.points[p];
    bal.points.insert(bal.points.end(), pt.X.data(), pt.X.data() + 3);
    for (const SfmReconstruction::Observation& ob : pt.observations) {
      const double f = rec.cameras[rec.views[ob.image].camera].intrinsics[0];
      const Eigen::Vector2d& r = rays[ob.image][ob.keypoint];
      bal.observations.push_back({camera_of[ob.image], static_cast<int>(p), f * r.x(), -f * r.y()});
    }
  }
  return bal;
}

Status StageColouredPly(const SfmReconstruction& rec, const std::filesystem::path& path, FileTransaction* transaction) {
  int cameras = 0;
  for (const SfmReconstruction::View& im : rec.views) cameras += im.registered ? 1 : 0;
  return transaction->Add(
      path,
      [&](std::ostream& os) {
        os << "ply\nformat binary_little_endian 1.0\ncomment rise sfm: points, then camera centres (red)\n"
           << "element vertex " << rec.points.size() + cameras << "\n"
           << "property float x\nproperty float y\nproperty float z\n"
           << "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n";
        auto vertex = [&](const Eigen::Vector3d& X, std::uint8_t r, std::uint8_t g, std::uint8_t b) {
          char buf[15];
          const float xyz[3] = {static_cast<float>(X.x()), static_cast<float>(X.y()), static_cast<float>(X.z())};
          std::memcpy(buf, xyz, 12);  // x86 and ARM are little-endian, as declared.
          buf[12] = static_cast<char>(r), buf[13] = static_cast<char>(g), buf[14] = static_cast<char>(b);
          os.write(buf, sizeof(buf));
        };
        for (const SfmReconstruction::Point& p : rec.points) vertex(p.X, p.rgb[0], p.rgb[1], p.rgb[2]);
        for (const SfmReconstruction::View& im : rec.views) {
          if (!im.registered) continue;
          const Eigen::Vector3d c = -RotationOf(im.cam_from_world).transpose() * im.cam_from_world.tail<3>();
          vertex(c, 255, 0, 0);
        }
        return Status::Ok();
      },
      /*binary=*/true);
}

Result<std::string> TracksPng(const SfmReconstruction& rec, const Image& pixels, int last) {
  if (pixels.empty()) return Status::InvalidArgument("tracks image: empty image");
  if (Status s = pixels.Validate(); !s.ok()) return Status::InvalidArgument("tracks image: " + s.message());
  if (last < 0 || last >= static_cast<int>(rec.views.size())) {
    return Status::InvalidArgument("tracks image: image " + std::to_string(last) + " of " +
                                   std::to_string(rec.views.size()));
  }
  const cv::Mat given = internal::CvView(pixels);
  cv::Mat canvas;
  if (given.channels() == 1) {
    cv::cvtColor(given, canvas, cv::COLOR_GRAY2BGR);
  } else if (given.channels() == 4) {
    cv::cvtColor(given, canvas, cv::COLOR_BGRA2BGR);
  } else {
    canvas = given.clone();  // drawn on: never through the caller's pixels.
  }
  for (const SfmReconstruction::Point& p : rec.points) {
    const SfmReconstruction::Observation* here = nullptr;
    std::vector<cv::Point> path;
    for (const SfmReconstruction::Observation& ob : p.observations) {
      const Eigen::Vector2d& k = rec.views[ob.image].keypoints[ob.keypoint];
      path.emplace_back(static_cast<int>(std::lround(k.x())), static_cast<int>(std::lround(k.y())));
      if (ob.image == last) here = &ob;
    }
    if (here == nullptr) continue;
    cv::polylines(canvas, path, false, cv::Scalar(0, 200, 255), 1, cv::LINE_AA);
    const Eigen::Vector2d& k = rec.views[last].keypoints[here->keypoint];
    cv::circle(canvas, cv::Point(static_cast<int>(std::lround(k.x())), static_cast<int>(std::lround(k.y()))), 2,
               cv::Scalar(0, 255, 0), cv::FILLED, cv::LINE_AA);
  }
  std::vector<uchar> png;
  if (!cv::imencode(".png", canvas, png)) return Status::IoError("cannot encode the tracks image as PNG");
  return std::string(png.begin(), png.end());
}

}  // namespace rise
