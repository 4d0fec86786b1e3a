// SPDX-License-Identifier: BSD-3-Clause
#include "rise/sfm/synthetic_sequence.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <random>
#include <sstream>
#include <utility>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "rise/core/parallel.h"
#include "rise/core/so3.h"
#include "rise/io/atomic_file.h"
#include "sfm/opencv_views.h"

namespace rise {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kTexelM = 0.01;   // texture resolution: ~1 px at the box from 4 m with f = 500.
constexpr float kSkyGrey = 160.0f;

// An axis-aligned rectangle: points with x[axis] = value and the two other
// coordinates x[u_axis] in [lo_u, hi_u], x[v_axis] in [lo_v, hi_v].
struct Face {
  int axis, u_axis, v_axis;
  double value, lo_u, hi_u, lo_v, hi_v;
};

std::vector<Face> SceneFaces() {
  return {
      {2, 0, 1, 0.0, -6.0, 6.0, -6.0, 3.0},   // ground (up to the wall)
      {1, 0, 2, 3.0, -6.0, 6.0, 0.0, 4.0},    // back wall
      {0, 1, 2, -0.5, -0.5, 0.5, 0.0, 1.0},   // box -x
      {0, 1, 2, 0.5, -0.5, 0.5, 0.0, 1.0},    // box +x
      {1, 0, 2, -0.5, -0.5, 0.5, 0.0, 1.0},   // box -y (faces the cameras)
      {1, 0, 2, 0.5, -0.5, 0.5, 0.0, 1.0},    // box +y
      {2, 0, 1, 1.0, -0.5, 0.5, -0.5, 0.5},   // box top
  };
}

// Uniform in [0, 1) from the raw 32-bit draws of mt19937, whose sequence the
// standard fixes (std::uniform_real_distribution's is implementation-defined).
double Uniform(std::mt19937* rng) { return (*rng)() * (1.0 / 4294967296.0); }

// Random grey blobs of many sizes and contrasts, blurred by one texel so that
// bilinear sampling does not alias: corners and blob junctions for SIFT.
cv::Mat MakeTexture(const Face& face, uint32_t seed, int face_index) {
  const int cols = static_cast<int>(std::ceil((face.hi_u - face.lo_u) / kTexelM)) + 1;
  const int rows = static_cast<int>(std::ceil((face.hi_v - face.lo_v) / kTexelM)) + 1;
  std::mt19937 rng(seed * 7919u + static_cast<uint32_t>(face_index));
  cv::Mat texture(rows, cols, CV_8U, cv::Scalar(static_cast<int>(60 + 140 * Uniform(&rng))));
  const int blobs = rows * cols / 120;
  for (int i = 0; i < blobs; ++i) {
    const cv::Point centre(static_cast<int>(Uniform(&rng) * cols), static_cast<int>(Uniform(&rng) * rows));
    const double r = Uniform(&rng);
    const int radius = 3 + static_cast<int>(17.0 * r * r);
    const int grey = 20 + static_cast<int>(215.0 * Uniform(&rng));
    // LINE_8, not LINE_AA: the blur below smooths the edges anyway, at a fraction of the cost.
    cv::circle(texture, centre, radius, cv::Scalar(grey), cv::FILLED, cv::LINE_8);
  }
  cv::Mat blurred;
  cv::GaussianBlur(texture, blurred, cv::Size(0, 0), 1.0);
  cv::Mat out;
  blurred.convertTo(out, CV_32F);
  return out;
}

float SampleBilinear(const cv::Mat& texture, double x, double y) {
  x = std::clamp(x, 0.0, texture.cols - 1.0);
  y = std::clamp(y, 0.0, texture.rows - 1.0);
  const int x0 = std::min(static_cast<int>(x), texture.cols - 2);
  const int y0 = std::min(static_cast<int>(y), texture.rows - 2);
  const float fx = static_cast<float>(x - x0), fy = static_cast<float>(y - y0);
  const float* r0 = texture.ptr<float>(y0);
  const float* r1 = texture.ptr<float>(y0 + 1);
  return (1 - fy) * ((1 - fx) * r0[x0] + fx * r0[x0 + 1]) + fy * ((1 - fx) * r1[x0] + fx * r1[x0 + 1]);
}

struct Scene {
  std::vector<Face> faces;
  std::vector<cv::Mat> textures;
  std::vector<Eigen::Vector3d> markers;
  double marker_radius_sq;
};

// The colour (B, G, R) seen along the ray o + s d, s > 0.
Eigen::Vector3f Shade(const Scene& scene, const Eigen::Vector3d& o, const Eigen::Vector3d& d) {
  double best = std::numeric_limits<double>::infinity();
  int hit = -1;
  for (size_t f = 0; f < scene.faces.size(); ++f) {
    const Face& face = scene.faces[f];
    if (std::abs(d[face.axis]) < 1e-12) continue;
    const double s = (face.value - o[face.axis]) / d[face.axis];
    if (!(s > 1e-9) || s >= best) continue;
    const double u = o[face.u_axis] + s * d[face.u_axis], v = o[face.v_axis] + s * d[face.v_axis];
    if (u < face.lo_u || u > face.hi_u || v < face.lo_v || v > face.hi_v) continue;
    best = s;
    hit = static_cast<int>(f);
  }
  if (hit < 0) return Eigen::Vector3f::Constant(kSkyGrey);
  const Eigen::Vector3d p = o + best * d;
  for (const Eigen::Vector3d& m : scene.markers) {
    if ((p - m).squaredNorm() <= scene.marker_radius_sq) return Eigen::Vector3f(0.0f, 0.0f, 255.0f);
  }
  const Face& face = scene.faces[hit];
  const float g = SampleBilinear(scene.textures[hit], (p[face.u_axis] - face.lo_u) / kTexelM,
                                 (p[face.v_axis] - face.lo_v) / kTexelM);
  return Eigen::Vector3f::Constant(g);
}

Image Render(const Scene& scene,
             const SyntheticSequenceOptions& options,
             const PinholeIntrinsics& k,
             const Vector6d& cam_from_world) {
  const Eigen::Matrix3d R_wc = AngleAxisToRotationMatrix(cam_from_world.head<3>()).transpose();
  const Eigen::Vector3d centre = -R_wc * cam_from_world.tail<3>();
  Image image(options.width, options.height, 3);
  const int s = options.supersampling;
  const float inv_samples = 1.0f / static_cast<float>(s * s);
  ParallelFor(options.height, options.num_threads, [&](int begin, int end, int /*thread*/) {
    for (int y = begin; y < end; ++y) {
      for (int x = 0; x < options.width; ++x) {
        Eigen::Vector3f sum = Eigen::Vector3f::Zero();
        for (int j = 0; j < s; ++j) {
          for (int i = 0; i < s; ++i) {
            // Pixel (x, y) covers [x - 0.5, x + 0.5] (OpenCV: centres at integers).
            const double u = x + (i + 0.5) / s - 0.5, v = y + (j + 0.5) / s - 0.5;
            const Eigen::Vector3d ray_cam((u - k[2]) / k[0], (v - k[3]) / k[1], 1.0);
            sum += Shade(scene, centre, R_wc * ray_cam);
          }
        }
        uint8_t* out = &image.data[(static_cast<size_t>(y) * options.width + x) * 3];
        for (int c = 0; c < 3; ++c) {
          out[c] = static_cast<uint8_t>(std::clamp(std::lround(sum[c] * inv_samples), 0L, 255L));
        }
      }
    }
  });
  return image;
}

std::string Number(double x) {
  char buffer[32];
  std::snprintf(buffer, sizeof(buffer), "%.17g", x);
  return buffer;
}

}  // namespace

Status SyntheticSequenceOptions::Validate() const {
  const auto bad = [](const std::string& field, double value, const std::string& rule) {
    std::ostringstream s;
    s << "SyntheticSequenceOptions::" << field << " = " << value << ": " << rule;
    return Status::InvalidArgument(s.str());
  };
  if (num_views < 1 || num_views > 100000) return bad("num_views", num_views, "must be in [1, 100000]");
  if (width < 16 || width > 8192) return bad("width", width, "must be in [16, 8192]");
  if (height < 16 || height > 8192) return bad("height", height, "must be in [16, 8192]");
  if (!(focal_px > 0.0) || !std::isfinite(focal_px)) return bad("focal_px", focal_px, "must be > 0 and finite");
  if (!(arc_deg >= 0.0 && arc_deg < 360.0)) return bad("arc_deg", arc_deg, "must be in [0, 360)");
  if (!(radius_m > 0.8 && radius_m < 5.5)) return bad("radius_m", radius_m, "must be in (0.8, 5.5): outside the box, inside the scene");
  if (!(height_m > 0.0 && height_m < 4.0)) return bad("height_m", height_m, "must be in (0, 4): above the ground, below the wall's top");
  if (path == Path::kForward) {
    if (!(std::abs(forward_x_m) > 0.8 && std::abs(forward_x_m) < 5.5)) {
      return bad("forward_x_m", forward_x_m, "must be in (0.8, 5.5) in magnitude: beside the box, inside the scene");
    }
    const double end = -radius_m + forward_step_m * (num_views - 1);
    if (!(forward_step_m > 0.0) || !(end < 2.5)) {
      return bad("forward_step_m", forward_step_m, "must be > 0 and end the path before the back wall (y < 2.5)");
    }
  }
  if (supersampling < 1 || supersampling > 8) return bad("supersampling", supersampling, "must be in [1, 8]");
  if (num_threads < 1) return bad("num_threads", num_threads, "must be >= 1");
  if (!(marker_radius_m > 0.0) || !std::isfinite(marker_radius_m)) {
    return bad("marker_radius_m", marker_radius_m, "must be > 0 and finite");
  }
  for (size_t i = 0; i < markers.size(); ++i) {
    if (!markers[i].allFinite()) return bad("markers[" + std::to_string(i) + "].x", markers[i].x(), "must be finite");
  }
  return Status::Ok();
}

Vector6d LookAt(const Eigen::Vector3d& center, const Eigen::Vector3d& target) {
  const Eigen::Vector3d forward = (target - center).normalized();
  const Eigen::Vector3d right = forward.cross(Eigen::Vector3d::UnitZ());
  RISE_CHECK(right.norm() > 1e-9) << "LookAt: the view direction is vertical or center == target";
  const Eigen::Vector3d r = right.normalized();
  Eigen::Matrix3d R_wc;
  R_wc << r, forward.cross(r), forward;  // camera x right, y down, z forward, in world coordinates.
  const Eigen::Matrix3d R_cw = R_wc.transpose();
  Vector6d pose;
  pose << RotationMatrixToAngleAxis(R_cw), -R_cw * center;
  return pose;
}

Result<SyntheticSequence> RenderSyntheticSequence(const SyntheticSequenceOptions& options) {
  if (Status s = options.Validate(); !s.ok()) return s;
  Scene scene;
  scene.faces = SceneFaces();
  for (size_t f = 0; f < scene.faces.size(); ++f) {
    scene.textures.push_back(MakeTexture(scene.faces[f], options.seed, static_cast<int>(f)));
  }
  scene.markers = options.markers;
  scene.marker_radius_sq = options.marker_radius_m * options.marker_radius_m;

  SyntheticSequence sequence;
  sequence.width = options.width;
  sequence.height = options.height;
  sequence.intrinsics << options.focal_px, options.focal_px, 0.5 * (options.width - 1), 0.5 * (options.height - 1), 0,
      0, 0, 0, 0;
  const Eigen::Vector3d target(0.0, 0.0, 0.5);
  for (int i = 0; i < options.num_views; ++i) {
    const double fraction = options.num_views == 1 ? 0.5 : static_cast<double>(i) / (options.num_views - 1);
    const double a = (fraction - 0.5) * options.arc_deg * kPi / 180.0;
    Eigen::Vector3d centre(options.radius_m * std::sin(a), -options.radius_m * std::cos(a), options.height_m);
    Eigen::Vector3d look = target;
    if (options.path == SyntheticSequenceOptions::Path::kForward) {
      centre = Eigen::Vector3d(options.forward_x_m, -options.radius_m + options.forward_step_m * i, options.height_m);
      // Ahead and slightly down, so the textured ground fills the lower image.
      look = centre + Eigen::Vector3d(0.0, 4.0, -0.6);
    }
    char name[32];
    std::snprintf(name, sizeof(name), "view_%03d.png", i);
    sequence.names.push_back(name);
    sequence.cam_from_world.push_back(LookAt(centre, look));
    sequence.images.push_back(Render(scene, options, sequence.intrinsics, sequence.cam_from_world.back()));
  }
  return sequence;
}

Status WriteSyntheticSequence(const SyntheticSequence& sequence, const std::filesystem::path& directory) {
  std::error_code ec;
  if (!std::filesystem::is_directory(directory, ec)) return Status::IoError(directory.string() + ": not a directory");
  RISE_CHECK(sequence.images.size() == sequence.names.size() && sequence.images.size() == sequence.cam_from_world.size())
      << "WriteSyntheticSequence: " << sequence.images.size() << " images, " << sequence.names.size() << " names, "
      << sequence.cam_from_world.size() << " poses";
  FileTransaction transaction;
  for (size_t i = 0; i < sequence.images.size(); ++i) {
    const Image& image = sequence.images[i];
    if (Status s = image.Validate(); !s.ok() || image.empty()) {
      return Status::InvalidArgument(sequence.names[i] + ": " + (s.ok() ? std::string("empty image") : s.message()));
    }
    const cv::Mat mat = internal::CvView(image);
    std::vector<uint8_t> png;
    if (!cv::imencode(".png", mat, png)) return Status::IoError(sequence.names[i] + ": PNG encoding failed");
    const std::string bytes(png.begin(), png.end());
    if (Status s = transaction.Add(directory / sequence.names[i],
                                   [&](std::ostream& out) {
                                     out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
                                     return Status::Ok();
                                   },
                                   /*binary=*/true);
        !s.ok()) {
      return s;
    }
  }

  const PinholeIntrinsics& k = sequence.intrinsics;
  cv::FileStorage fs(".yaml", cv::FileStorage::WRITE | cv::FileStorage::MEMORY);
  fs << "image_width" << sequence.width << "image_height" << sequence.height;
  fs << "camera_matrix" << cv::Mat(cv::Matx33d(k[0], 0, k[2], 0, k[1], k[3], 0, 0, 1));
  fs << "distortion_coefficients" << cv::Mat(cv::Matx<double, 5, 1>(k[4], k[5], k[6], k[7], k[8]));
  const std::string yaml = fs.releaseAndGetString();
  if (Status s = transaction.Add(directory / "calibration.yaml",
                                 [&](std::ostream& out) {
                                   out << yaml;
                                   return Status::Ok();
                                 });
      !s.ok()) {
    return s;
  }

  std::ostringstream json;
  json << "{\n  \"width\": " << sequence.width << ",\n  \"height\": " << sequence.height << ",\n  \"intrinsics\": [";
  for (int i = 0; i < kPinholeIntrinsicsDim; ++i) json << (i ? ", " : "") << Number(k[i]);
  json << "],\n  \"intrinsics_order\": \"fx fy cx cy k1 k2 p1 p2 k3 (OpenCV pixel convention)\",\n  \"views\": [";
  for (size_t i = 0; i < sequence.images.size(); ++i) {
    const Vector6d& pose = sequence.cam_from_world[i];
    const Eigen::Quaterniond q = AngleAxisToQuaternion(pose.head<3>());
    const Eigen::Vector3d centre = -AngleAxisToRotationMatrix(pose.head<3>()).transpose() * pose.tail<3>();
    json << (i ? "," : "") << "\n    {\"name\": \"" << sequence.names[i] << "\", \"cam_from_world\": [";
    for (int j = 0; j < 6; ++j) json << (j ? ", " : "") << Number(pose[j]);
    json << "], \"qvec\": [" << Number(q.w()) << ", " << Number(q.x()) << ", " << Number(q.y()) << ", "
         << Number(q.z()) << "], \"center\": [" << Number(centre.x()) << ", " << Number(centre.y()) << ", "
         << Number(centre.z()) << "]}";
  }
  json << "\n  ]\n}\n";
  const std::string json_text = json.str();
  if (Status s = transaction.Add(directory / "ground_truth.json",
                                 [&](std::ostream& out) {
                                   out << json_text;
                                   return Status::Ok();
                                 });
      !s.ok()) {
    return s;
  }
  return transaction.Commit();
}

}  // namespace rise
