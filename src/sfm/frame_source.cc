// SPDX-License-Identifier: BSD-3-Clause
#include "rise/sfm/frame_source.h"

#include <cstdio>
#include <exception>
#include <future>
#include <string>
#include <utility>

#include <opencv2/core.hpp>
#include <opencv2/videoio.hpp>

#include "rise/core/timer.h"
#include "rise/sfm/calibration.h"
#include "sfm/opencv_views.h"
#include "sfm/vlfeat_sift.h"

namespace rise {

struct FrameSource::Impl {
  FrameSourceOptions options;
  bool video_input = false;
  std::vector<std::filesystem::path> files;
  size_t next_file = 0;
  cv::VideoCapture video;
  int next_frame = 0;
  // Declared last so that it is destroyed first: its destructor waits for
  // the read in flight, which uses the members above.
  std::future<std::optional<Frame>> pending;

  // Reads the next frame into *frame on the prefetch thread; false at the end.
  bool Load(Frame* frame);
  // Load without exceptions: std::nullopt at the end.
  std::optional<Frame> LoadGuarded();
  void Prefetch() {
    pending = std::async(std::launch::async, [this] { return LoadGuarded(); });
  }
};

bool FrameSource::Impl::Load(Frame* out) {
  Frame& frame = *out;
  if (!video_input) {
    if (next_file >= files.size()) return false;
    frame.path = files[next_file];
    frame.name = frame.path.filename().string();
    next_file += options.every;
    frame.image = ReadImage(frame.path);
    if (frame.image.ok()) frame.exif_focal_px = ExifFocalLengthPx(frame.path, frame.image->width, frame.image->height);
  } else {
    cv::Mat mat;
    for (;;) {
      bool ok = false;
      try {
        ok = video.read(mat);
      } catch (const cv::Exception&) {
        ok = false;
      }
      if (!ok) return false;
      if (next_frame++ % options.every == 0) break;
    }
    char name[32];
    std::snprintf(name, sizeof(name), "frame_%06d.png", next_frame - 1);
    frame.name = name;
    frame.image = internal::ImageFromCv(mat);
    if (!frame.image.ok()) frame.image = Status::IoError(frame.name + ": " + frame.image.status().message());
  }
  if (options.detect && frame.image.ok()) {
    Timer t;
    frame.features = DetectFeatures(*frame.image, *options.detect);
    frame.features_time_s = t.ElapsedSeconds();
  } else if (!frame.image.ok()) {
    frame.features = frame.image.status();
  }
  return true;
}

std::optional<Frame> FrameSource::Impl::LoadGuarded() {
  // An exception (OpenCV's, or an allocation failing on a huge image) must
  // not cross the future into the caller: it becomes that frame's error,
  // on the image if it came before the image was read, else on the features.
  Frame frame;
  try {
    if (!Load(&frame)) return std::nullopt;
  } catch (const std::exception& e) {
    const std::string where = frame.path.empty() ? frame.name : frame.path.string();
    const Status error = Status::IoError((where.empty() ? std::string("frame") : where) + ": " + e.what());
    if (frame.image.ok()) {
      frame.features = error;
    } else {
      frame.image = error;
      frame.features = error;
    }
  }
  return frame;
}

Status FrameSourceOptions::Validate() const {
  if (every < 1) return Status::InvalidArgument("FrameSourceOptions::every = " + std::to_string(every) + ": must be >= 1");
  if (detect) {
    if (Status s = detect->Validate(); !s.ok()) return Status::InvalidArgument("FrameSourceOptions::detect: " + s.message());
  }
  return Status::Ok();
}

FrameSource::FrameSource(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) { impl_->Prefetch(); }
FrameSource::FrameSource(FrameSource&&) noexcept = default;
FrameSource& FrameSource::operator=(FrameSource&&) noexcept = default;
FrameSource::~FrameSource() {
  impl_.reset();  // waits for the frame in flight.
  internal::ReleaseKeptSiftFilters();
}

Result<FrameSource> FrameSource::Files(std::vector<std::filesystem::path> files, const FrameSourceOptions& options) {
  if (Status s = options.Validate(); !s.ok()) return s;
  auto impl = std::make_unique<Impl>();
  impl->options = options;
  impl->files = std::move(files);
  return FrameSource(std::move(impl));
}

Result<FrameSource> FrameSource::Folder(const std::filesystem::path& folder, const FrameSourceOptions& options) {
  if (Status s = options.Validate(); !s.ok()) return s;
  Result<std::vector<std::filesystem::path>> listed = ListImages(folder);
  if (!listed.ok()) return listed.status();
  return Files(std::move(*listed), options);
}

Result<FrameSource> FrameSource::Video(const std::filesystem::path& path, const FrameSourceOptions& options) {
  if (Status s = options.Validate(); !s.ok()) return s;
  auto impl = std::make_unique<Impl>();
  impl->options = options;
  impl->video_input = true;
  bool opened = false;
  try {
    // FFmpeg only: trying every backend on a file that is not a video
    // also starts GStreamer's device probing (libusb), which leaks and
    // prints assertions, for nothing a file needs.
    opened = impl->video.open(path.string(), cv::CAP_FFMPEG);
  } catch (const cv::Exception&) {
    opened = false;
  }
  if (!opened) return Status::IoError(path.string() + ": not a video FFmpeg can read");
  return FrameSource(std::move(impl));
}

Result<FrameSource> FrameSource::Open(const std::filesystem::path& input, const FrameSourceOptions& options) {
  std::error_code ec;
  if (std::filesystem::is_directory(input, ec)) return Folder(input, options);
  if (!std::filesystem::is_regular_file(input, ec)) return Status::IoError(input.string() + ": no such file or folder");
  Result<FrameSource> video = Video(input, options);
  if (!video.ok() && video.status().code() == Status::Code::kIoError) {
    return Status::IoError(input.string() + ": not a folder of images nor a video FFmpeg can read");
  }
  return video;
}

std::optional<Frame> FrameSource::Next() {
  if (!impl_ || !impl_->pending.valid()) return std::nullopt;
  std::optional<Frame> frame = impl_->pending.get();
  // After the end nothing more is read: a video could otherwise yield a
  // frame after a failed read.
  if (frame) impl_->Prefetch();
  return frame;
}

bool FrameSource::is_video() const { return impl_ && impl_->video_input; }

int FrameSource::size() const {
  if (!impl_ || impl_->video_input) return -1;
  const size_t every = static_cast<size_t>(impl_->options.every);
  return static_cast<int>((impl_->files.size() + every - 1) / every);
}

}  // namespace rise
