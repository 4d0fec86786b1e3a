// SPDX-License-Identifier: BSD-3-Clause
// FrameSource: a folder in name order (every N-th), a list of files as
// given, missing and corrupt files as errors naming them with the frames
// after them still read, the end of input, features detected ahead, a
// video's frames, and sources dropped mid-stream without hanging.
#include "rise/sfm/frame_source.h"

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <optional>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>

#include "rise/sfm/features.h"

namespace rise {
namespace {

namespace fs = std::filesystem;

class FrameSourceTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("rise_frame_source_test_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }

  // A textured w x h BGR image whose first pixel's blue is `tag`.
  static cv::Mat Textured(int tag, int w = 96, int h = 64) {
    cv::Mat m(h, w, CV_8UC3);
    cv::randu(m, 0, 255);
    m.at<cv::Vec3b>(0, 0) = cv::Vec3b(static_cast<uchar>(tag), 0, 0);
    return m;
  }
  fs::path WritePng(const std::string& name, int tag) {
    const fs::path p = dir_ / name;
    EXPECT_TRUE(cv::imwrite(p.string(), Textured(tag)));
    return p;
  }
  // Every frame left, by name.
  static std::vector<Frame> Drain(FrameSource* source) {
    std::vector<Frame> frames;
    while (std::optional<Frame> f = source->Next()) frames.push_back(std::move(*f));
    return frames;
  }

  fs::path dir_;
};

TEST_F(FrameSourceTest, FolderInNameOrderAndEveryNth) {
  WritePng("c.png", 3);
  WritePng("a.png", 1);
  WritePng("b.PNG", 2);
  std::ofstream(dir_ / "notes.txt") << "not an image";
  fs::create_directories(dir_ / "sub.png");  // a folder, not a file
  Result<FrameSource> source = FrameSource::Folder(dir_, FrameSourceOptions());
  ASSERT_TRUE(source.ok()) << source.status().message();
  EXPECT_FALSE(source->is_video());
  EXPECT_EQ(source->size(), 3);
  const std::vector<Frame> frames = Drain(&*source);
  ASSERT_EQ(frames.size(), 3u);
  const std::vector<std::string> names{"a.png", "b.PNG", "c.png"};
  for (size_t i = 0; i < frames.size(); ++i) {
    EXPECT_EQ(frames[i].name, names[i]);
    EXPECT_EQ(frames[i].path, dir_ / names[i]);
    ASSERT_TRUE(frames[i].image.ok()) << frames[i].image.status().message();
    EXPECT_EQ(frames[i].image->width, 96);
    EXPECT_EQ(frames[i].image->height, 64);
    EXPECT_EQ(frames[i].image->channels, 3);
    EXPECT_EQ(frames[i].image->pixel(0, 0)[0], i + 1) << "the pixels of " << names[i];
    EXPECT_FALSE(frames[i].features.ok());  // not asked for
  }
  // The end stays the end.
  EXPECT_FALSE(source->Next().has_value());
  EXPECT_FALSE(source->Next().has_value());

  FrameSourceOptions every;
  every.every = 2;
  Result<FrameSource> odd = FrameSource::Folder(dir_, every);
  ASSERT_TRUE(odd.ok());
  EXPECT_EQ(odd->size(), 2);
  const std::vector<Frame> kept = Drain(&*odd);
  ASSERT_EQ(kept.size(), 2u);
  EXPECT_EQ(kept[0].name, "a.png");
  EXPECT_EQ(kept[1].name, "c.png");
}

TEST_F(FrameSourceTest, FilesAsGivenWithMissingAndCorruptOnesAsErrorsNamingThem) {
  const fs::path a = WritePng("a.png", 1), b = WritePng("b.png", 2);
  std::ofstream(dir_ / "corrupt.jpg") << "\xFF\xD8\xFF garbage that ends early";
  std::ofstream(dir_ / "junk.png") << "not a png at all";
  Result<FrameSource> source =
      FrameSource::Files({b, dir_ / "missing.png", dir_ / "corrupt.jpg", dir_ / "junk.png", a}, FrameSourceOptions());
  ASSERT_TRUE(source.ok());
  const std::vector<Frame> frames = Drain(&*source);
  ASSERT_EQ(frames.size(), 5u);
  EXPECT_EQ(frames[0].name, "b.png");
  EXPECT_TRUE(frames[0].image.ok());
  for (int i : {1, 2, 3}) {
    ASSERT_FALSE(frames[i].image.ok()) << frames[i].name;
    EXPECT_NE(frames[i].image.status().message().find(frames[i].name), std::string::npos)
        << frames[i].image.status().message();
    EXPECT_FALSE(frames[i].features.ok());
  }
  EXPECT_EQ(frames[1].name, "missing.png");
  EXPECT_NE(frames[2].image.status().message().find("truncated JPEG"), std::string::npos)
      << frames[2].image.status().message();
  EXPECT_EQ(frames[4].name, "a.png");
  ASSERT_TRUE(frames[4].image.ok());
  EXPECT_EQ(frames[4].image->pixel(0, 0)[0], 1);

  // No files: a valid, empty input.
  Result<FrameSource> none = FrameSource::Files({}, FrameSourceOptions());
  ASSERT_TRUE(none.ok());
  EXPECT_EQ(none->size(), 0);
  EXPECT_FALSE(none->Next().has_value());
}

TEST_F(FrameSourceTest, FeaturesAreDetectedAheadAsDetectFeaturesDoes) {
  const fs::path a = WritePng("a.png", 1);
  FrameSourceOptions options;
  options.detect = FeatureOptions();
  options.detect->type = FeatureType::kSift;
  options.detect->max_features = 200;
  Result<FrameSource> source = FrameSource::Files({a, dir_ / "missing.png"}, options);
  ASSERT_TRUE(source.ok());
  std::optional<Frame> f = source->Next();
  ASSERT_TRUE(f.has_value());
  ASSERT_TRUE(f->features.ok()) << f->features.status().message();
  const Result<ViewFeatures> direct = DetectFeatures(*f->image, *options.detect);
  ASSERT_TRUE(direct.ok());
  EXPECT_GT(f->features->keypoints.size(), 10u);
  EXPECT_EQ(f->features->keypoints, direct->keypoints);
  EXPECT_GE(f->features_time_s, 0.0);
  std::optional<Frame> missing = source->Next();
  ASSERT_TRUE(missing.has_value());
  ASSERT_FALSE(missing->features.ok());
  EXPECT_NE(missing->features.status().message().find("missing.png"), std::string::npos);
  EXPECT_FALSE(source->Next().has_value());
}

TEST_F(FrameSourceTest, BadInputsAreErrorsNamingThem) {
  Result<FrameSource> empty_folder = FrameSource::Folder(dir_, FrameSourceOptions());
  ASSERT_FALSE(empty_folder.ok());
  EXPECT_NE(empty_folder.status().message().find("no images"), std::string::npos) << empty_folder.status().message();
  const fs::path nowhere = dir_ / "nowhere";
  Result<FrameSource> missing = FrameSource::Open(nowhere, FrameSourceOptions());
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.status().message(), nowhere.string() + ": no such file or folder");
  std::ofstream(dir_ / "notes.txt") << "not a video";
  Result<FrameSource> text = FrameSource::Open(dir_ / "notes.txt", FrameSourceOptions());
  ASSERT_FALSE(text.ok());
  EXPECT_EQ(text.status().message(), (dir_ / "notes.txt").string() + ": not a folder of images nor a video FFmpeg can read");
  FrameSourceOptions bad;
  bad.every = 0;
  Result<FrameSource> zero = FrameSource::Files({}, bad);
  ASSERT_FALSE(zero.ok());
  EXPECT_NE(zero.status().message().find("every"), std::string::npos) << zero.status().message();
  bad.every = 1;
  bad.detect = FeatureOptions();
  bad.detect->max_features = 0;
  EXPECT_FALSE(FrameSource::Files({}, bad).ok());
}

// Dropping a source (or moving it) with a frame in flight waits for that
// frame and returns; nothing is left running.
TEST_F(FrameSourceTest, DroppedMidStreamDoesNotHang) {
  std::vector<fs::path> files;
  for (int i = 0; i < 5; ++i) files.push_back(WritePng("v" + std::to_string(i) + ".png", i));
  files.insert(files.begin() + 1, dir_ / "missing.png");
  {
    Result<FrameSource> source = FrameSource::Files(files, FrameSourceOptions());
    ASSERT_TRUE(source.ok());
  }
  {
    Result<FrameSource> source = FrameSource::Files(files, FrameSourceOptions());
    ASSERT_TRUE(source.ok());
    ASSERT_TRUE(source->Next().has_value());
    ASSERT_TRUE(source->Next().has_value());  // the missing one
    FrameSource moved = std::move(*source);
    std::optional<Frame> f = moved.Next();
    ASSERT_TRUE(f.has_value());
    EXPECT_EQ(f->name, "v1.png");
  }
}

// A short MJPEG video (OpenCV's own encoder, so no codec is needed): its
// frames in order with video names, every N-th counted over all frames.
TEST_F(FrameSourceTest, VideoFramesInOrder) {
  const fs::path path = dir_ / "clip.avi";
  {
    cv::VideoWriter writer;
    try {
      writer.open(path.string(), cv::CAP_FFMPEG, cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 10.0, cv::Size(96, 64));
    } catch (const cv::Exception&) {
    }
    if (!writer.isOpened()) GTEST_SKIP() << "OpenCV cannot write an MJPEG AVI here";
    for (int i = 0; i < 5; ++i) writer.write(cv::Mat(64, 96, CV_8UC3, cv::Scalar(40 * i, 40 * i, 40 * i)));
  }
  FrameSourceOptions options;
  options.every = 2;
  Result<FrameSource> source = FrameSource::Open(path, options);
  ASSERT_TRUE(source.ok()) << source.status().message();
  EXPECT_TRUE(source->is_video());
  EXPECT_EQ(source->size(), -1);
  const std::vector<Frame> frames = Drain(&*source);
  ASSERT_EQ(frames.size(), 3u);
  for (size_t i = 0; i < frames.size(); ++i) {
    char name[32];
    std::snprintf(name, sizeof(name), "frame_%06zu.png", 2 * i);
    EXPECT_EQ(frames[i].name, name);
    EXPECT_TRUE(frames[i].path.empty());
    ASSERT_TRUE(frames[i].image.ok()) << frames[i].image.status().message();
    EXPECT_EQ(frames[i].image->width, 96);
    EXPECT_EQ(frames[i].image->channels, 3);
    EXPECT_NEAR(frames[i].image->pixel(48, 32)[1], 80.0 * i, 6.0);  // JPEG-compressed grey 40 * frame
  }
}

}  // namespace
}  // namespace rise
