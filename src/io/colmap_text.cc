// SPDX-License-Identifier: BSD-3-Clause
#include "rise/io/colmap_text.h"

#include <algorithm>
#include <cctype>
#include <fstream>
#include <functional>
#include <map>
#include <sstream>
#include <unordered_map>
#include <utility>

#include "rise/io/atomic_file.h"

namespace rise {
namespace {

// COLMAP's camera models and their parameter counts (colmap/src/base/camera_models.h).
const std::map<std::string, int>& ModelParamCounts() {
  static const std::map<std::string, int> counts = {
      {"SIMPLE_PINHOLE", 3}, {"PINHOLE", 4}, {"SIMPLE_RADIAL", 4}, {"RADIAL", 5}, {"OPENCV", 8},
      {"OPENCV_FISHEYE", 8}, {"FULL_OPENCV", 12}, {"FOV", 5}, {"SIMPLE_RADIAL_FISHEYE", 4},
      {"RADIAL_FISHEYE", 5}, {"THIN_PRISM_FISHEYE", 12}};
  return counts;
}

bool HasWhitespace(const std::string& s) {
  return std::any_of(s.begin(), s.end(), [](unsigned char c) { return std::isspace(c) != 0; });
}

// COLMAP sets precision(17) on each file before its header, in the default
// float format: %.17g, which also round-trips every double.
void SetPrecision(std::ostream& out) { out.precision(17); }

Status WriteCameras(const ColmapModel& model, std::ostream& out) {
  SetPrecision(out);
  out << "# Camera list with one line of data per camera:\n"
      << "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
      << "# Number of cameras: " << model.cameras.size() << "\n";
  for (const ColmapCamera& c : model.cameras) {
    out << c.camera_id << " " << c.model << " " << c.width << " " << c.height;
    for (const double p : c.params) out << " " << p;
    out << "\n";
  }
  return Status::Ok();
}

Status WriteImages(const ColmapModel& model, std::ostream& out) {
  size_t observations = 0;
  for (const ColmapImage& image : model.images) {
    for (const ColmapPoint2D& p : image.points2d) observations += p.point3d_id != -1 ? 1 : 0;
  }
  const double mean = model.images.empty() ? 0.0 : static_cast<double>(observations) / model.images.size();
  SetPrecision(out);
  out << "# Image list with two lines of data per image:\n"
      << "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n"
      << "#   POINTS2D[] as (X, Y, POINT3D_ID)\n"
      << "# Number of images: " << model.images.size() << ", mean observations per image: " << mean << "\n";
  for (const ColmapImage& image : model.images) {
    out << image.image_id << " " << image.qvec[0] << " " << image.qvec[1] << " " << image.qvec[2] << " "
        << image.qvec[3] << " " << image.tvec[0] << " " << image.tvec[1] << " " << image.tvec[2] << " "
        << image.camera_id << " " << image.name << "\n";
    for (size_t i = 0; i < image.points2d.size(); ++i) {
      const ColmapPoint2D& p = image.points2d[i];
      out << (i ? " " : "") << p.xy.x() << " " << p.xy.y() << " " << p.point3d_id;
    }
    out << "\n";  // An image without 2-D points still has its (empty) second line.
  }
  return Status::Ok();
}

Status WritePoints(const ColmapModel& model, std::ostream& out) {
  size_t elements = 0;
  for (const ColmapPoint3D& p : model.points) elements += p.track.size();
  const double mean = model.points.empty() ? 0.0 : static_cast<double>(elements) / model.points.size();
  SetPrecision(out);
  out << "# 3D point list with one line of data per point:\n"
      << "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)\n"
      << "# Number of points: " << model.points.size() << ", mean track length: " << mean << "\n";
  for (const ColmapPoint3D& p : model.points) {
    out << p.point3d_id << " " << p.xyz.x() << " " << p.xyz.y() << " " << p.xyz.z() << " " << int{p.rgb[0]} << " "
        << int{p.rgb[1]} << " " << int{p.rgb[2]} << " " << p.error;
    for (const ColmapTrackElement& e : p.track) out << " " << e.image_id << " " << e.point2d_idx;
    out << "\n";
  }
  return Status::Ok();
}

// Line-by-line reader that knows its file name and line number for messages.
class LineReader {
 public:
  LineReader(std::istream* in, std::string file) : in_(in), file_(std::move(file)) {}
  // The next line that is neither empty nor a '#' comment; false at the end.
  bool NextDataLine(std::string* line) {
    while (NextLine(line)) {
      const size_t first = line->find_first_not_of(" \t\r");
      if (first == std::string::npos || (*line)[first] == '#') continue;
      return true;
    }
    return false;
  }
  // The very next line, whatever it holds (images.txt's POINTS2D line may be empty).
  bool NextLine(std::string* line) {
    if (!std::getline(*in_, *line)) return false;
    ++line_number_;
    if (!line->empty() && line->back() == '\r') line->pop_back();
    return true;
  }
  Status Error(const std::string& what) const {
    return Status::ParseError(file_ + ":" + std::to_string(line_number_) + ": " + what);
  }
  const std::string& file() const { return file_; }

 private:
  std::istream* in_;
  std::string file_;
  int line_number_ = 0;
};

// Reads exactly what `fields` asks of one line; anything left over or missing is an error.
template <typename... T>
bool ParseFields(std::istringstream& s, T*... fields) {
  return static_cast<bool>((s >> ... >> *fields));
}

bool AtEnd(std::istringstream& s) {
  s >> std::ws;
  return s.eof();
}

// The frame the three readers share: opens `path` and hands each data line
// to parse_line, which reports errors with reader->Error (naming the file and
// line) and may take further lines from the reader. Stops at the first error.
Status ForEachDataLine(const std::filesystem::path& path,
                       const std::function<Status(const std::string& line, LineReader* reader)>& parse_line) {
  std::ifstream in(path);
  if (!in.is_open()) return Status::IoError(path.string() + ": cannot open for reading");
  LineReader reader(&in, path.string());
  std::string line;
  while (reader.NextDataLine(&line)) {
    if (Status s = parse_line(line, &reader); !s.ok()) return s;
  }
  if (in.bad()) return Status::IoError(path.string() + ": read error");
  return Status::Ok();
}

Status ReadCameras(const std::filesystem::path& path, ColmapModel* model) {
  return ForEachDataLine(path, [model](const std::string& line, LineReader* reader) {
    std::istringstream s(line);
    ColmapCamera c;
    if (!ParseFields(s, &c.camera_id, &c.model, &c.width, &c.height)) {
      return reader->Error("expected CAMERA_ID MODEL WIDTH HEIGHT PARAMS[]");
    }
    const auto count = ModelParamCounts().find(c.model);
    if (count == ModelParamCounts().end()) return reader->Error("unknown camera model '" + c.model + "'");
    double p;
    while (s >> p) c.params.push_back(p);
    if (!AtEnd(s)) return reader->Error("camera " + std::to_string(c.camera_id) + ": a parameter is not a number");
    if (static_cast<int>(c.params.size()) != count->second) {
      return reader->Error("camera " + std::to_string(c.camera_id) + ": model " + c.model + " has " +
                           std::to_string(count->second) + " parameters, found " + std::to_string(c.params.size()));
    }
    model->cameras.push_back(std::move(c));
    return Status::Ok();
  });
}

Status ReadImages(const std::filesystem::path& path, ColmapModel* model) {
  return ForEachDataLine(path, [model](const std::string& line, LineReader* reader) {
    std::istringstream s(line);
    ColmapImage image;
    if (!ParseFields(s, &image.image_id, &image.qvec[0], &image.qvec[1], &image.qvec[2], &image.qvec[3],
                     &image.tvec[0], &image.tvec[1], &image.tvec[2], &image.camera_id, &image.name) ||
        !AtEnd(s)) {
      return reader->Error("expected IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME");
    }
    std::string points_line;
    if (!reader->NextLine(&points_line)) {
      return reader->Error("image " + std::to_string(image.image_id) + ": missing its POINTS2D line");
    }
    std::istringstream p(points_line);
    ColmapPoint2D point;
    while (p >> point.xy[0]) {
      if (!ParseFields(p, &point.xy[1], &point.point3d_id)) {
        return reader->Error("image " + std::to_string(image.image_id) + ": POINTS2D entry " +
                             std::to_string(image.points2d.size()) + ": expected X Y POINT3D_ID");
      }
      image.points2d.push_back(point);
    }
    if (!AtEnd(p)) {
      return reader->Error("image " + std::to_string(image.image_id) + ": POINTS2D entry " +
                           std::to_string(image.points2d.size()) + ": expected X Y POINT3D_ID");
    }
    model->images.push_back(std::move(image));
    return Status::Ok();
  });
}

Status ReadPoints(const std::filesystem::path& path, ColmapModel* model) {
  return ForEachDataLine(path, [model](const std::string& line, LineReader* reader) {
    std::istringstream s(line);
    ColmapPoint3D point;
    int rgb[3];
    if (!ParseFields(s, &point.point3d_id, &point.xyz[0], &point.xyz[1], &point.xyz[2], &rgb[0], &rgb[1], &rgb[2],
                     &point.error)) {
      return reader->Error("expected POINT3D_ID X Y Z R G B ERROR TRACK[]");
    }
    for (int c = 0; c < 3; ++c) {
      if (rgb[c] < 0 || rgb[c] > 255) {
        return reader->Error("point " + std::to_string(point.point3d_id) + ": colour component " +
                             std::to_string(rgb[c]) + " outside [0, 255]");
      }
      point.rgb[c] = static_cast<uint8_t>(rgb[c]);
    }
    ColmapTrackElement e;
    bool paired = true;
    while (s >> e.image_id) {
      if (!(s >> e.point2d_idx)) {
        paired = false;
        break;
      }
      point.track.push_back(e);
    }
    if (!paired || !AtEnd(s)) {
      return reader->Error("point " + std::to_string(point.point3d_id) + ": track element " +
                           std::to_string(point.track.size()) + ": expected IMAGE_ID POINT2D_IDX");
    }
    model->points.push_back(std::move(point));
    return Status::Ok();
  });
}

}  // namespace

ColmapCamera ColmapCameraFromPinhole(int camera_id, const PinholeIntrinsics& k, int width, int height) {
  ColmapCamera c;
  c.camera_id = camera_id;
  c.width = width;
  c.height = height;
  c.params = {k[0], k[1], k[2] + 0.5, k[3] + 0.5};
  const bool distorted = (k.tail<5>().array() != 0.0).any();
  if (!distorted) {
    c.model = "PINHOLE";
  } else if (k[8] == 0.0) {
    c.model = "OPENCV";
    c.params.insert(c.params.end(), {k[4], k[5], k[6], k[7]});
  } else {
    // FULL_OPENCV: fx fy cx cy k1 k2 p1 p2 k3 k4 k5 k6 (k4..k6 rational, zero here).
    c.model = "FULL_OPENCV";
    c.params.insert(c.params.end(), {k[4], k[5], k[6], k[7], k[8], 0.0, 0.0, 0.0});
  }
  return c;
}

Result<PinholeIntrinsics> PinholeFromColmapCamera(const ColmapCamera& c) {
  const std::string name = "camera " + std::to_string(c.camera_id) + " (" + c.model + ")";
  const auto count = ModelParamCounts().find(c.model);
  if (count != ModelParamCounts().end() && static_cast<int>(c.params.size()) != count->second) {
    return Status::InvalidArgument(name + ": expected " + std::to_string(count->second) + " parameters, found " +
                                   std::to_string(c.params.size()));
  }
  const std::vector<double>& p = c.params;
  PinholeIntrinsics k = PinholeIntrinsics::Zero();
  if (c.model == "SIMPLE_PINHOLE" || c.model == "SIMPLE_RADIAL" || c.model == "RADIAL") {
    k.head<4>() << p[0], p[0], p[1], p[2];
    if (c.model != "SIMPLE_PINHOLE") k[4] = p[3];
    if (c.model == "RADIAL") k[5] = p[4];
  } else if (c.model == "PINHOLE" || c.model == "OPENCV" || c.model == "FULL_OPENCV") {
    k.head<4>() << p[0], p[1], p[2], p[3];
    if (c.model != "PINHOLE") k.segment<4>(4) << p[4], p[5], p[6], p[7];
    if (c.model == "FULL_OPENCV") {
      if (p[9] != 0.0 || p[10] != 0.0 || p[11] != 0.0) {
        return Status::InvalidArgument(name + ": k4, k5, k6 must be zero for rise's 5-coefficient model");
      }
      k[8] = p[8];
    }
  } else {
    return Status::InvalidArgument(name + ": not a pinhole-radtan model");
  }
  k[2] -= 0.5;
  k[3] -= 0.5;
  return k;
}

Status ValidateColmapModel(const ColmapModel& model) {
  std::unordered_map<int, const ColmapCamera*> cameras;
  for (const ColmapCamera& c : model.cameras) {
    const std::string name = "camera " + std::to_string(c.camera_id);
    if (!cameras.emplace(c.camera_id, &c).second) return Status::InvalidArgument(name + ": duplicate CAMERA_ID");
    const auto count = ModelParamCounts().find(c.model);
    if (count == ModelParamCounts().end()) return Status::InvalidArgument(name + ": unknown model '" + c.model + "'");
    if (static_cast<int>(c.params.size()) != count->second) {
      return Status::InvalidArgument(name + ": model " + c.model + " has " + std::to_string(count->second) +
                                     " parameters, found " + std::to_string(c.params.size()));
    }
    if (c.width <= 0 || c.height <= 0) return Status::InvalidArgument(name + ": size must be positive");
  }
  std::unordered_map<int, const ColmapImage*> images;
  for (const ColmapImage& image : model.images) {
    const std::string name = "image " + std::to_string(image.image_id);
    if (!images.emplace(image.image_id, &image).second) return Status::InvalidArgument(name + ": duplicate IMAGE_ID");
    if (cameras.count(image.camera_id) == 0) {
      return Status::InvalidArgument(name + ": CAMERA_ID " + std::to_string(image.camera_id) + " does not exist");
    }
    if (image.name.empty() || HasWhitespace(image.name)) {
      return Status::InvalidArgument(name + ": NAME '" + image.name + "' must be non-empty without whitespace");
    }
  }
  std::unordered_map<int64_t, const ColmapPoint3D*> points;
  for (const ColmapPoint3D& p : model.points) {
    const std::string name = "point " + std::to_string(p.point3d_id);
    if (p.point3d_id < 0) return Status::InvalidArgument(name + ": POINT3D_ID must be >= 0");
    if (!points.emplace(p.point3d_id, &p).second) return Status::InvalidArgument(name + ": duplicate POINT3D_ID");
    for (const ColmapTrackElement& e : p.track) {
      const auto image = images.find(e.image_id);
      if (image == images.end()) {
        return Status::InvalidArgument(name + ": track IMAGE_ID " + std::to_string(e.image_id) + " does not exist");
      }
      const std::vector<ColmapPoint2D>& p2 = image->second->points2d;
      if (e.point2d_idx < 0 || e.point2d_idx >= static_cast<int>(p2.size()) ||
          p2[e.point2d_idx].point3d_id != p.point3d_id) {
        return Status::InvalidArgument(name + ": track element (" + std::to_string(e.image_id) + ", " +
                                       std::to_string(e.point2d_idx) + ") is not a 2-D point of this 3-D point");
      }
    }
  }
  for (const ColmapImage& image : model.images) {
    for (size_t i = 0; i < image.points2d.size(); ++i) {
      const int64_t id = image.points2d[i].point3d_id;
      if (id == -1) continue;
      const auto p = points.find(id);
      const bool listed = p != points.end() &&
                          std::any_of(p->second->track.begin(), p->second->track.end(), [&](const ColmapTrackElement& e) {
                            return e.image_id == image.image_id && e.point2d_idx == static_cast<int>(i);
                          });
      if (!listed) {
        return Status::InvalidArgument("image " + std::to_string(image.image_id) + ": 2-D point " + std::to_string(i) +
                                       ": POINT3D_ID " + std::to_string(id) +
                                       " does not exist or does not list it in its track");
      }
    }
  }
  return Status::Ok();
}

Status StageColmapText(const ColmapModel& model, const std::filesystem::path& directory, FileTransaction* transaction) {
  if (Status s = ValidateColmapModel(model); !s.ok()) return Status::InvalidArgument("COLMAP model: " + s.message());
  std::error_code ec;
  if (!std::filesystem::is_directory(directory, ec)) {
    return Status::IoError(directory.string() + ": not a directory");
  }
  const auto cameras = [&](std::ostream& out) { return WriteCameras(model, out); };
  const auto images = [&](std::ostream& out) { return WriteImages(model, out); };
  const auto points = [&](std::ostream& out) { return WritePoints(model, out); };
  if (Status s = transaction->Add(directory / "cameras.txt", cameras); !s.ok()) return s;
  if (Status s = transaction->Add(directory / "images.txt", images); !s.ok()) return s;
  return transaction->Add(directory / "points3D.txt", points);
}

Status WriteColmapText(const ColmapModel& model, const std::filesystem::path& directory) {
  FileTransaction transaction;
  if (Status s = StageColmapText(model, directory, &transaction); !s.ok()) return s;
  return transaction.Commit();
}

Result<ColmapModel> ReadColmapText(const std::filesystem::path& directory) {
  ColmapModel model;
  if (Status s = ReadCameras(directory / "cameras.txt", &model); !s.ok()) return s;
  if (Status s = ReadImages(directory / "images.txt", &model); !s.ok()) return s;
  if (Status s = ReadPoints(directory / "points3D.txt", &model); !s.ok()) return s;
  if (Status s = ValidateColmapModel(model); !s.ok()) {
    return Status::ParseError(directory.string() + ": inconsistent COLMAP model: " + s.message());
  }
  return model;
}

}  // namespace rise
