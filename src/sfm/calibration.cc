// SPDX-License-Identifier: BSD-3-Clause
#include "rise/sfm/calibration.h"

#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iterator>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include <libexif/exif-data.h>
#include <opencv2/core.hpp>

namespace rise {
namespace {

std::string Describe(const std::vector<double>& v) {
  std::ostringstream s;
  s.precision(17);
  s << "[";
  for (size_t i = 0; i < v.size(); ++i) s << (i ? ", " : "") << v[i];
  s << "]";
  return s.str();
}

// What OpenCV's FileStorage reader made of the file, before rise validates
// it: the numbers of a node, or why it has none.
struct RawNode {
  bool present = false;
  bool numeric = false;  // present and read as numbers
  std::vector<double> numbers;
  std::string why;  // present, not numeric: what it is instead
};
struct RawSize {
  bool present = false;
  bool positive_int = false;
  int value = 0;
};
struct RawCalibration {
  enum Outcome : int { kRead, kNotOpened, kMalformed };
  Outcome outcome = kRead;
  std::string malformed;  // kMalformed: OpenCV's reason
  RawNode k, d;
  RawSize width, height;
};

// A matrix node (`!!opencv-matrix` / `type_id="opencv-matrix"`) or a plain
// sequence of numbers, flattened row by row.
RawNode ReadNode(const cv::FileNode& node) {
  RawNode raw;
  raw.present = !node.empty();
  if (!raw.present) return raw;
  if (node.isMap()) {
    cv::Mat m;
    try {
      node >> m;
    } catch (const cv::Exception& e) {
      raw.why = "a matrix node OpenCV cannot read (" + e.err + ")";
      return raw;
    }
    if (m.empty()) {
      raw.why = "a matrix node without data";
      return raw;
    }
    if (m.channels() != 1) {
      raw.why = "a matrix with " + std::to_string(m.channels()) + " channels";
      return raw;
    }
    // OpenCV clamps each entry to an 8- or 16-bit type's range while reading
    // (dt: u turns fx = 520 into 255), so such a matrix cannot be trusted.
    if (m.depth() == CV_8U || m.depth() == CV_8S || m.depth() == CV_16U || m.depth() == CV_16S) {
      static const char* const kNames[] = {"u (8-bit unsigned)", "c (8-bit signed)", "w (16-bit unsigned)",
                                           "s (16-bit signed)"};
      raw.why = std::string("a matrix of dt ") + kNames[m.depth()] +
                ", whose entries OpenCV clamps to that type's range while reading (store it as dt: d)";
      return raw;
    }
    m.convertTo(m, CV_64F);
    for (int r = 0; r < m.rows; ++r) {
      for (int c = 0; c < m.cols; ++c) raw.numbers.push_back(m.at<double>(r, c));
    }
    raw.numeric = true;
    return raw;
  }
  if (node.isSeq()) {
    for (cv::FileNodeIterator it = node.begin(); it != node.end(); ++it) {
      const cv::FileNode item = *it;
      if (!item.isReal() && !item.isInt()) {
        raw.numbers.clear();
        raw.why = "a sequence with a non-numeric entry";
        return raw;
      }
      raw.numbers.push_back(static_cast<double>(item));
    }
    raw.numeric = true;
    return raw;
  }
  raw.why = node.isString() ? "a string" : "a scalar";
  return raw;
}

RawSize ReadSizeNode(const cv::FileNode& node) {
  RawSize raw;
  raw.present = !node.empty();
  if (raw.present && node.isInt() && static_cast<int>(node) > 0) {
    raw.positive_int = true;
    raw.value = static_cast<int>(node);
  }
  return raw;
}

// `text` is the whole file, read once: OpenCV parses it from memory.
RawCalibration ReadWithOpenCv(const std::string& text) {
  RawCalibration raw;
  try {
    cv::FileStorage fs(text, cv::FileStorage::READ | cv::FileStorage::MEMORY);
    if (!fs.isOpened()) {
      raw.outcome = RawCalibration::kNotOpened;
      return raw;
    }
    raw.k = ReadNode(fs["camera_matrix"]);
    raw.d = ReadNode(fs["distortion_coefficients"]);
    raw.width = ReadSizeNode(fs["image_width"]);
    raw.height = ReadSizeNode(fs["image_height"]);
  } catch (const cv::Exception& e) {
    // FileStorage throws on malformed YAML/XML; e.what() names OpenCV's own source line, err its reason.
    raw.outcome = RawCalibration::kMalformed;
    raw.malformed = e.err;
  } catch (const std::exception& e) {
    // Some malformed files reach the standard library first (std::length_error).
    raw.outcome = RawCalibration::kMalformed;
    raw.malformed = std::string("OpenCV's reader failed (") + e.what() + ")";
  }
  return raw;
}

// ---- What OpenCV read, across a pipe (the child writes, the parent reads) ----

void PutBytes(std::string* out, const void* p, size_t n) {
  if (n > 0) out->append(static_cast<const char*>(p), n);
}
template <typename T>
void Put(std::string* out, T v) {
  PutBytes(out, &v, sizeof(v));
}
void PutString(std::string* out, const std::string& s) {
  Put<uint64_t>(out, s.size());
  out->append(s);
}
void PutNode(std::string* out, const RawNode& n) {
  Put<uint8_t>(out, n.present);
  Put<uint8_t>(out, n.numeric);
  Put<uint64_t>(out, n.numbers.size());
  PutBytes(out, n.numbers.data(), n.numbers.size() * sizeof(double));
  PutString(out, n.why);
}
void PutSize(std::string* out, const RawSize& n) {
  Put<uint8_t>(out, n.present);
  Put<uint8_t>(out, n.positive_int);
  Put<int32_t>(out, n.value);
}
std::string Serialize(const RawCalibration& raw) {
  std::string out;
  Put<int32_t>(&out, raw.outcome);
  PutString(&out, raw.malformed);
  PutNode(&out, raw.k);
  PutNode(&out, raw.d);
  PutSize(&out, raw.width);
  PutSize(&out, raw.height);
  return out;
}

class Reader {
 public:
  explicit Reader(const std::string& bytes) : bytes_(bytes) {}
  bool Bytes(void* p, size_t n) {
    if (n > bytes_.size() - at_) return false;
    if (n == 0) return true;  // p may be an empty vector's null data()
    std::memcpy(p, bytes_.data() + at_, n);
    at_ += n;
    return true;
  }
  template <typename T>
  bool Get(T* v) {
    return Bytes(v, sizeof(T));
  }
  bool String(std::string* s) {
    uint64_t n = 0;
    if (!Get(&n) || n > bytes_.size() - at_) return false;
    s->assign(bytes_, at_, n);
    at_ += n;
    return true;
  }
  bool Node(RawNode* node) {
    uint8_t present = 0, numeric = 0;
    uint64_t count = 0;
    if (!Get(&present) || !Get(&numeric) || !Get(&count) || count > (bytes_.size() - at_) / sizeof(double)) return false;
    node->present = present;
    node->numeric = numeric;
    node->numbers.resize(count);
    return Bytes(node->numbers.data(), count * sizeof(double)) && String(&node->why);
  }
  bool Size(RawSize* size) {
    uint8_t present = 0, positive = 0;
    int32_t value = 0;
    if (!Get(&present) || !Get(&positive) || !Get(&value)) return false;
    size->present = present;
    size->positive_int = positive;
    size->value = value;
    return true;
  }
  bool AtEnd() const { return at_ == bytes_.size(); }

 private:
  const std::string& bytes_;
  size_t at_ = 0;
};

bool Deserialize(const std::string& bytes, RawCalibration* raw) {
  Reader r(bytes);
  int32_t outcome = 0;
  if (!r.Get(&outcome) || outcome < RawCalibration::kRead || outcome > RawCalibration::kMalformed) return false;
  raw->outcome = static_cast<RawCalibration::Outcome>(outcome);
  return r.String(&raw->malformed) && r.Node(&raw->k) && r.Node(&raw->d) && r.Size(&raw->width) &&
         r.Size(&raw->height) && r.AtEnd();
}

// OpenCV 4.6's FileStorage parsers crash and hang on some malformed files
// (found by tests/fuzz: tests/fuzz/crashers/calibration holds them). A file
// may not take rise down, so OpenCV parses in a child process, which hands
// back only what it read, and rise's own checks run here in the caller. A
// parse takes milliseconds; kParseTimeoutMs bounds one that loops.
constexpr int kParseTimeoutMs = 10000;

Result<RawCalibration> ReadIsolated(const std::string& file, const std::string& text) {
  int fds[2];
  if (::pipe(fds) != 0) return Status::IoError(file + ": cannot read calibration: pipe: " + std::strerror(errno));
  std::fflush(nullptr);
  const pid_t child = ::fork();
  if (child < 0) {
    const int err = errno;
    ::close(fds[0]);
    ::close(fds[1]);
    return Status::IoError(file + ": cannot read calibration: fork: " + std::strerror(err));
  }
  if (child == 0) {
    // The caller's crash handlers (a sanitizer's, a fuzzer's, an
    // application's crash reporter) are not for a parser crash that rise
    // handles: the child dies by the signal and the parent reports it.
    for (int sig : {SIGSEGV, SIGBUS, SIGABRT, SIGFPE, SIGILL}) ::signal(sig, SIG_DFL);
    ::close(fds[0]);
    const std::string bytes = Serialize(ReadWithOpenCv(text));
    size_t done = 0;
    while (done < bytes.size()) {
      const ssize_t n = ::write(fds[1], bytes.data() + done, bytes.size() - done);
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) ::_exit(3);
      done += static_cast<size_t>(n);
    }
    ::_exit(0);
  }
  ::close(fds[1]);
  std::string bytes;
  char buf[4096];
  bool timed_out = false;
  for (;;) {
    pollfd pfd{fds[0], POLLIN, 0};
    const int ready = ::poll(&pfd, 1, kParseTimeoutMs);
    if (ready < 0 && errno == EINTR) continue;
    if (ready <= 0) {
      timed_out = true;
      ::kill(child, SIGKILL);
      break;
    }
    const ssize_t n = ::read(fds[0], buf, sizeof(buf));
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) break;
    bytes.append(buf, static_cast<size_t>(n));
  }
  ::close(fds[0]);
  int status = 0;
  while (::waitpid(child, &status, 0) < 0 && errno == EINTR) {
  }
  if (timed_out) {
    return Status::ParseError(file + ": malformed OpenCV FileStorage file: OpenCV's reader did not finish in " +
                              std::to_string(kParseTimeoutMs / 1000) + " s");
  }
  RawCalibration raw;
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0 || !Deserialize(bytes, &raw)) {
    return Status::ParseError(file + ": malformed OpenCV FileStorage file: OpenCV's reader crashed on it" +
                              (WIFSIGNALED(status) ? " (signal " + std::to_string(WTERMSIG(status)) + ")" : std::string()));
  }
  return raw;
}

Result<CameraCalibration> Validate(const std::string& file, const RawCalibration& raw) {
  if (raw.outcome == RawCalibration::kNotOpened) {
    return Status::IoError(file + ": cannot open as an OpenCV FileStorage (YAML or XML) file");
  }
  if (raw.outcome == RawCalibration::kMalformed) {
    return Status::ParseError(file + ": malformed OpenCV FileStorage file: " + raw.malformed);
  }
  CameraCalibration calibration;
  if (!raw.k.present) return Status::ParseError(file + ": missing node 'camera_matrix' (expected a 3x3 matrix)");
  if (!raw.k.numeric) {
    return Status::ParseError(file + ": node 'camera_matrix': expected a 3x3 matrix, found " + raw.k.why);
  }
  const std::vector<double>& k = raw.k.numbers;
  if (k.size() != 9) {
    return Status::ParseError(file + ": node 'camera_matrix': expected a 3x3 matrix (9 entries), found " +
                              std::to_string(k.size()) + " entries");
  }
  if (!std::all_of(k.begin(), k.end(), [](double x) { return std::isfinite(x); }) || !(k[0] > 0.0) || !(k[4] > 0.0) ||
      k[3] != 0.0 || k[6] != 0.0 || k[7] != 0.0 || k[8] != 1.0) {
    return Status::ParseError(file + ": node 'camera_matrix': expected [fx 0 cx; 0 fy cy; 0 0 1] with fx, fy > 0, found " +
                              Describe(k));
  }
  // rise's model has no skew; a calibration with one would be silently wrong.
  if (std::abs(k[1]) > 1e-9 * k[0]) {
    return Status::ParseError(file + ": node 'camera_matrix': skew " + std::to_string(k[1]) +
                              " is not supported (rise's pinhole model has none)");
  }
  if (!raw.d.present) {
    return Status::ParseError(file + ": missing node 'distortion_coefficients' (expected k1 k2 p1 p2 [k3])");
  }
  if (!raw.d.numeric) {
    return Status::ParseError(file + ": node 'distortion_coefficients': expected 4 or 5 numbers, found " + raw.d.why);
  }
  const std::vector<double>& d = raw.d.numbers;
  if (d.size() < 4) {
    return Status::ParseError(file + ": node 'distortion_coefficients': expected at least 4 entries (k1 k2 p1 p2), found " +
                              std::to_string(d.size()));
  }
  if (!std::all_of(d.begin(), d.end(), [](double x) { return std::isfinite(x); })) {
    return Status::ParseError(file + ": node 'distortion_coefficients': non-finite entry in " + Describe(d));
  }
  for (size_t i = 5; i < d.size(); ++i) {
    if (d[i] != 0.0) {
      return Status::ParseError(file + ": node 'distortion_coefficients': entry " + std::to_string(i) + " = " +
                                std::to_string(d[i]) +
                                " is not zero; rise's model has 5 coefficients (k1 k2 p1 p2 k3), not the rational or "
                                "thin-prism ones");
    }
  }
  calibration.intrinsics << k[0], k[4], k[2], k[5], d[0], d[1], d[2], d[3], d.size() > 4 ? d[4] : 0.0;
  for (const auto& [name, size] : {std::pair<const char*, const RawSize&>{"image_width", raw.width},
                                   std::pair<const char*, const RawSize&>{"image_height", raw.height}}) {
    if (size.present && !size.positive_int) {
      return Status::ParseError(file + ": node '" + name + "': expected a positive integer");
    }
  }
  if (raw.width.present != raw.height.present) {
    return Status::ParseError(file + ": node '" + std::string(raw.width.present ? "image_height" : "image_width") +
                              "' is missing while its partner is given");
  }
  calibration.image_width = raw.width.value;
  calibration.image_height = raw.height.value;
  return calibration;
}

}  // namespace

Result<CameraCalibration> ReadCalibration(const std::filesystem::path& path) {
  const std::string file = path.string();
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) {
    return Status::IoError(file + ": cannot read calibration: " +
                           (std::filesystem::exists(path, ec) ? "not a regular file" : "no such file"));
  }
  // YAML, XML and JSON are text: a NUL byte means a file of another kind
  // (and OpenCV 4.6's XML reader dereferences null on one in the declaration).
  std::ifstream in(path, std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (!in.is_open() || in.bad()) return Status::IoError(file + ": cannot read calibration: " + std::strerror(errno));
  if (bytes.empty()) return Status::ParseError(file + ": empty file (expected an OpenCV FileStorage YAML, XML or JSON file)");
  if (const size_t nul = bytes.find('\0'); nul != std::string::npos) {
    return Status::ParseError(file + ": byte " + std::to_string(nul) +
                              " is NUL: not a text file (expected an OpenCV FileStorage YAML, XML or JSON file)");
  }
  Result<RawCalibration> raw = ReadIsolated(file, bytes);
  if (!raw.ok()) return raw.status();
  return Validate(file, *raw);
}

std::vector<std::string> CalibrationWarnings(const CameraCalibration& calibration, int width, int height) {
  std::vector<std::string> warnings;
  if (calibration.image_width > 0 && calibration.image_height > 0) {
    width = calibration.image_width;
    height = calibration.image_height;
  }
  if (width <= 0 || height <= 0) return warnings;
  const double cx = calibration.intrinsics[2], cy = calibration.intrinsics[3];
  // OpenCV's pixel centres are at integers: the image spans [-0.5, size - 0.5].
  if (cx < -0.5 || cx > width - 0.5 || cy < -0.5 || cy > height - 0.5) {
    std::ostringstream s;
    s << "principal point (" << cx << ", " << cy << ") lies outside the " << width << " x " << height
      << " image; the calibration is used as given, check that it belongs to these images";
    warnings.push_back(s.str());
  }
  return warnings;
}

CameraCalibration GuessIntrinsics(int width, int height) { return GuessIntrinsics(width, height, 1.2 * std::max(width, height)); }

CameraCalibration GuessIntrinsics(int width, int height, double focal_px) {
  RISE_CHECK(width > 0 && height > 0 && focal_px > 0.0)
      << "GuessIntrinsics(" << width << ", " << height << ", " << focal_px << ")";
  CameraCalibration c;
  c.intrinsics << focal_px, focal_px, 0.5 * (width - 1), 0.5 * (height - 1), 0, 0, 0, 0, 0;
  c.image_width = width;
  c.image_height = height;
  return c;
}

namespace {

// One EXIF-IFD value as a double (SHORT, LONG or RATIONAL); 0 if absent.
double ExifNumber(ExifData* data, ExifTag tag) {
  ExifEntry* e = exif_content_get_entry(data->ifd[EXIF_IFD_EXIF], tag);
  if (e == nullptr || e->components < 1 || e->data == nullptr) return 0.0;
  const ExifByteOrder order = exif_data_get_byte_order(data);
  switch (e->format) {
    case EXIF_FORMAT_SHORT: return exif_get_short(e->data, order);
    case EXIF_FORMAT_LONG: return exif_get_long(e->data, order);
    case EXIF_FORMAT_RATIONAL: {
      const ExifRational r = exif_get_rational(e->data, order);
      return r.denominator != 0 ? static_cast<double>(r.numerator) / r.denominator : 0.0;
    }
    default: return 0.0;
  }
}

}  // namespace

double ExifFocalLengthPx(const std::filesystem::path& image, int width, int height) {
  if (width <= 0 || height <= 0) return 0.0;
  ExifData* data = exif_data_new_from_file(image.string().c_str());
  if (data == nullptr) return 0.0;
  // FocalLength over a sensor width from FocalPlaneXResolution is not used:
  // resized copies keep the original's resolution (balbianello's says a
  // 3 mm sensor, f = 3765 px, where Bundler has 519 px).
  const double f35 = ExifNumber(data, EXIF_TAG_FOCAL_LENGTH_IN_35MM_FILM);
  exif_data_unref(data);
  const double f = f35 * std::hypot(width, height) / std::hypot(36.0, 24.0);
  return std::isfinite(f) && f > 0.0 ? f : 0.0;
}

void DownscaledSize(int width, int height, int max_dim, int* new_width, int* new_height) {
  RISE_CHECK(width > 0 && height > 0) << "DownscaledSize(" << width << ", " << height << ")";
  *new_width = width;
  *new_height = height;
  const int largest = std::max(width, height);
  if (max_dim <= 0 || largest <= max_dim) return;
  const double s = static_cast<double>(max_dim) / largest;
  // cv::resize(src, dst, Size(), s, s) uses round(s * size); keep at least one pixel.
  *new_width = std::max(1, static_cast<int>(std::lround(s * width)));
  *new_height = std::max(1, static_cast<int>(std::lround(s * height)));
}

Result<CameraCalibration> ScaleCalibration(const CameraCalibration& calibration, int new_width, int new_height) {
  if (calibration.image_width <= 0 || calibration.image_height <= 0) {
    return Status::InvalidArgument("ScaleCalibration: the calibration's image size is unknown (image_width/image_height)");
  }
  if (new_width <= 0 || new_height <= 0) {
    return Status::InvalidArgument("ScaleCalibration: new size " + std::to_string(new_width) + "x" +
                                   std::to_string(new_height) + " must be positive");
  }
  const double sx = static_cast<double>(new_width) / calibration.image_width;
  const double sy = static_cast<double>(new_height) / calibration.image_height;
  CameraCalibration out = calibration;
  PinholeIntrinsics& k = out.intrinsics;
  k[0] *= sx;
  k[1] *= sy;
  // cv::resize samples dst pixel x at src (x + 0.5) / s - 0.5: pixel centres, not corners, scale.
  k[2] = sx * (k[2] + 0.5) - 0.5;
  k[3] = sy * (k[3] + 0.5) - 0.5;
  out.image_width = new_width;
  out.image_height = new_height;
  return out;
}

}  // namespace rise
