// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_SFM_FRAME_SOURCE_H_
#define RISE_SFM_FRAME_SOURCE_H_

#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "rise/core/status.h"
#include "rise/sfm/features.h"
#include "rise/sfm/image.h"

namespace rise {

// One input view, read (and, if asked, detected) ahead of its use.
struct Frame {
  std::string name;            // the file's name, or "frame_000123.png" for video frame 123.
  std::filesystem::path path;  // the file read; empty for a video frame.
  // The pixels, or why not: ReadImage's error, naming the file. A bad file
  // is one frame's error, and the frames after it still come.
  Result<Image> image = Status::IoError("not read");
  // With FrameSourceOptions::detect: DetectFeatures of the image (or the
  // image's error), and its time; otherwise "not detected".
  Result<ViewFeatures> features = Status::IoError("not detected");
  double features_time_s = 0.0;
  double exif_focal_px = 0.0;  // ExifFocalLengthPx of the file; 0: none (and for video frames).
};

struct FrameSourceOptions {
  int every = 1;  // use every N-th image or frame (>= 1), counting from the first.
  // Detect each frame's features on the prefetch thread too: detection is
  // the largest stage on big images and shares no state with registration.
  std::optional<FeatureOptions> detect;
  // OK, or InvalidArgument naming the field.
  Status Validate() const;
};

// The views of `rise sfm` in input order: a folder's images in name order
// (ListImages), a list of image files as given, or a video's frames (FFmpeg).
// While the caller works on one frame, the next is read, decoded (and
// detected) on a background thread, so reading costs no time when the caller
// is slower. Not thread-safe: one consumer calls Next(). Destruction waits for
// the frame in flight, which always finishes (a read either succeeds or errs).
class FrameSource {
 public:
  // A folder's images; IoError / InvalidArgument (ListImages) when it cannot
  // be listed or holds none.
  static Result<FrameSource> Folder(const std::filesystem::path& folder, const FrameSourceOptions& options);
  // The files given, in that order (none is a valid, empty input); files are
  // only opened when read, so a missing one is that frame's error.
  static Result<FrameSource> Files(std::vector<std::filesystem::path> files, const FrameSourceOptions& options);
  // A video file; IoError naming it when FFmpeg cannot open it. A frame
  // that fails to decode ends the video (what OpenCV reports).
  static Result<FrameSource> Video(const std::filesystem::path& video, const FrameSourceOptions& options);
  // A folder (Folder) or else a video (Video); IoError naming `input` when
  // it is neither, with `rise sfm`'s messages.
  static Result<FrameSource> Open(const std::filesystem::path& input, const FrameSourceOptions& options);

  FrameSource(FrameSource&&) noexcept;
  FrameSource& operator=(FrameSource&&) noexcept;
  ~FrameSource();

  // The next frame, waiting for it if it is still being read, and starts
  // reading the one after; std::nullopt at the end of the input.
  std::optional<Frame> Next();
  bool is_video() const;
  // The number of images of a folder or list after `every`; -1 for a video.
  int size() const;

 private:
  struct Impl;
  explicit FrameSource(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace rise

#endif  // RISE_SFM_FRAME_SOURCE_H_
