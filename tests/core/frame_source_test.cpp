// core/frame_source.h: the stored "<video>#<frame>" path (format, parse, the
// rule for a still whose name holds a '#'), read_frame on stills and on a real
// video, and FrameSource's sequential and seeking reads.
//
// The video is written here with cv::VideoWriter as synth --video writes its
// views (FFmpeg's MPEG-4 Part 2 'mp4v' in Debian's OpenCV build,
// synth/session_synth.cpp): 12 frames of 96x64, each a smooth gradient with a
// bright square whose position encodes the frame number, so a read of the
// wrong frame shows. Measured here: a decoded frame differs from the frame
// written by a mean of at most 2.4 grey levels (the codec's loss), from the
// frames written before and after it by at least 11.7.

#include <fstream>
#include <functional>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/error.h"
#include "core/frame_source.h"
#include "core/image_io.h"
#include "test_support.h"

namespace egocap {
namespace {

namespace fs = std::filesystem;
using ::testing::AllOf;
using ::testing::HasSubstr;

constexpr int kFrames = 12;

cv::Mat synthetic_frame(int i) {
  cv::Mat m(64, 96, CV_8UC3);
  for (int y = 0; y < m.rows; ++y)
    for (int x = 0; x < m.cols; ++x)
      m.at<cv::Vec3b>(y, x) = cv::Vec3b(static_cast<uchar>(40 + x), static_cast<uchar>(60 + y), 90);
  // Frames i and i + 1 put the square in places that do not overlap.
  cv::rectangle(m, cv::Rect(4 + 20 * (i % 4), 4 + 20 * (i / 4), 14, 14), cv::Scalar(250, 250, 250), cv::FILLED);
  return m;
}

double mean_abs_diff(const cv::Mat& a, const cv::Mat& b) {
  cv::Mat d;
  cv::absdiff(a, b, d);
  const cv::Scalar m = cv::mean(d);
  return (m[0] + m[1] + m[2]) / 3.0;
}

fs::path write_video(const fs::path& dir) {
  const fs::path file = dir / "clip.mp4";
  cv::VideoWriter w(file.string(), cv::VideoWriter::fourcc('m', 'p', '4', 'v'), 30.0, cv::Size(96, 64));
  EXPECT_TRUE(w.isOpened()) << "this OpenCV cannot write mp4v";
  for (int i = 0; i < kFrames; ++i) w.write(synthetic_frame(i));
  w.release();
  return file;
}

std::string message_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const InputError& e) {
    return e.what();
  }
  return "(no InputError)";
}

TEST(FramePath, FormatIsVideoHashFrame) {
  EXPECT_EQ(format_frame_path("views/cam00.mp4", 0), "views/cam00.mp4#0");
  EXPECT_EQ(format_frame_path("views/cam00.mp4", 1234), "views/cam00.mp4#1234");
  EXPECT_THAT(message_of([] { format_frame_path("views/cam00.mp4", -1); }),
              AllOf(HasSubstr("views/cam00.mp4"), HasSubstr(">= 0")));
}

TEST(FramePath, ParseTellsVideoFramesFromStills) {
  const fs::path dir = test::scratch_dir();
  const fs::path video = write_video(dir);
  write_image(dir / "shot#2.png", synthetic_frame(0));  // a still whose name holds '#<digits>'

  const FramePath v = parse_frame_path(format_frame_path(video, 7));
  EXPECT_EQ(v.file, video);
  ASSERT_TRUE(v.video_frame.has_value());
  EXPECT_EQ(*v.video_frame, 7);
  EXPECT_EQ(*parse_frame_path(video.string() + "#0").video_frame, 0);
  EXPECT_EQ(*parse_frame_path(video.string() + "#007").video_frame, 7);

  // An existing file is a still, '#' or not.
  const FramePath still = parse_frame_path(dir / "shot#2.png");
  EXPECT_EQ(still.file, dir / "shot#2.png");
  EXPECT_FALSE(still.video_frame.has_value());
  EXPECT_FALSE(parse_frame_path(video).video_frame.has_value());
  // Before the '#' no existing file: a still (missing), not a video frame.
  EXPECT_FALSE(parse_frame_path(dir / "gone.mp4#3").video_frame.has_value());
  EXPECT_FALSE(parse_frame_path(dir / "#3").video_frame.has_value());
  EXPECT_FALSE(parse_frame_path(dir / "frames#1" / "000001.png").video_frame.has_value());

  // An existing video and a suffix that is not a non-negative int: InputError naming the path.
  for (const std::string bad : {"#", "#x", "#-1", "#+1", "#3.5", "# 3", "#2147483648", "#99999999999"}) {
    const std::string stored = video.string() + bad;
    EXPECT_THAT(message_of([&] { parse_frame_path(stored); }),
                AllOf(HasSubstr(stored + ":"), HasSubstr("non-negative integer")))
        << bad;
  }
  EXPECT_EQ(*parse_frame_path(video.string() + "#2147483647").video_frame, 2147483647);
}

TEST(FramePath, FrameFileExistsLooksAtTheVideoForAVideoFrame) {
  const fs::path dir = test::scratch_dir();
  const fs::path video = write_video(dir);
  EXPECT_TRUE(frame_file_exists(format_frame_path(video, 3)));
  EXPECT_TRUE(frame_file_exists(format_frame_path(video, 500)));  // exists; that frame does not (read says so)
  EXPECT_TRUE(frame_file_exists(video.string() + "#x"));        // exists; its number is what is wrong
  EXPECT_FALSE(frame_file_exists(dir / "gone.mp4#3"));
  EXPECT_FALSE(frame_file_exists(dir / "gone.png"));
}

TEST(ReadFrame, StillsReadAsReadImageDoes) {
  const fs::path dir = test::scratch_dir();
  const cv::Mat img = synthetic_frame(3);
  write_image(dir / "a.png", img);
  write_image(dir / "shot#2.png", img);
  write_image(dir / "b.tif", img);
  for (const char* name : {"a.png", "shot#2.png", "b.tif"}) {
    const cv::Mat back = read_frame(dir / name);
    ASSERT_EQ(back.type(), CV_8UC3) << name;
    EXPECT_EQ(cv::norm(back, img, cv::NORM_INF), 0.0) << name;
    cv::Mat into;
    read_frame_into(dir / name, into);
    EXPECT_EQ(cv::norm(into, img, cv::NORM_INF), 0.0) << name;
  }
  EXPECT_THAT(message_of([&] { read_frame(dir / "gone.png"); }), HasSubstr((dir / "gone.png").string()));
  EXPECT_THAT(message_of([&] { read_frame(dir / "gone.mp4#3"); }),
              AllOf(HasSubstr((dir / "gone.mp4#3").string()), HasSubstr("no such file"),
                    HasSubstr("neither a still nor a frame of an existing video")));
  std::ofstream(dir / "broken.png") << "not a png";
  EXPECT_THAT(message_of([&] { read_frame(dir / "broken.png"); }), HasSubstr((dir / "broken.png").string()));
}

TEST(ReadFrame, VideoFramesAreTheFramesWrittenAndTheSequentialReads) {
  const fs::path dir = test::scratch_dir();
  const fs::path video = write_video(dir);
  // The decoder's own frames, in order, as cv::VideoCapture gives them.
  std::vector<cv::Mat> sequential;
  {
    cv::VideoCapture cap(video.string());
    ASSERT_TRUE(cap.isOpened());
    for (cv::Mat m; cap.read(m);) sequential.push_back(m.clone());
  }
  ASSERT_EQ(static_cast<int>(sequential.size()), kFrames);
  double worst_own = 0, best_neighbour = 1e9;
  // Out of order on purpose: each read seeks.
  for (const int k : {7, 0, 11, 3, 4, 1}) {
    const cv::Mat m = read_frame(format_frame_path(video, k));
    ASSERT_EQ(m.type(), CV_8UC3) << k;
    ASSERT_EQ(m.size(), cv::Size(96, 64)) << k;
    EXPECT_EQ(cv::norm(m, sequential[static_cast<size_t>(k)], cv::NORM_INF), 0.0) << "frame " << k;
    worst_own = std::max(worst_own, mean_abs_diff(m, synthetic_frame(k)));
    for (const int n : {k - 1, k + 1})
      if (n >= 0 && n < kFrames) best_neighbour = std::min(best_neighbour, mean_abs_diff(m, synthetic_frame(n)));
    cv::Mat into(5, 5, CV_8UC1);
    read_frame_into(format_frame_path(video, k), into);
    EXPECT_EQ(cv::norm(into, m, cv::NORM_INF), 0.0) << k;
  }
  std::printf("mp4v 96x64: mean |decoded - written| <= %.2f grey levels; to a neighbouring frame >= %.2f\n",
              worst_own, best_neighbour);
  EXPECT_LT(worst_own, 4.0);
  EXPECT_GT(best_neighbour, 8.0);
  EXPECT_THAT(message_of([&] { read_frame(format_frame_path(video, kFrames)); }),
              AllOf(HasSubstr(format_frame_path(video, kFrames) + ":"), HasSubstr("no frame 12")));
  std::ofstream(dir / "notes.txt") << "not a video";
  EXPECT_THAT(message_of([&] { read_frame((dir / "notes.txt").string() + "#0"); }),
              AllOf(HasSubstr("notes.txt#0"), HasSubstr("cannot open")));
}

TEST(FrameSourceTest, VideoReadsInOrderAndSeeksOtherwise) {
  const fs::path dir = test::scratch_dir();
  const fs::path video = write_video(dir);
  FrameSource src = FrameSource::video(video);
  EXPECT_TRUE(src.is_video());
  EXPECT_EQ(src.path_of(5), video.string() + "#5");
  EXPECT_EQ(src.probe(0), FrameStatus::kOk);
  EXPECT_EQ(src.probe(kFrames - 1), FrameStatus::kOk);
  EXPECT_EQ(src.probe(kFrames), FrameStatus::kMissing);
  std::vector<cv::Mat> in_order;
  for (int k = 0; k < kFrames; ++k) {
    FrameStatus st = FrameStatus::kUnreadable;
    in_order.push_back(src.read(k, &st));
    ASSERT_EQ(st, FrameStatus::kOk) << k;
  }
  for (const int k : {9, 2, 2, 10}) {  // jumps back and forth, and one repeat
    FrameStatus st = FrameStatus::kUnreadable;
    const cv::Mat m = src.read(k, &st);
    ASSERT_EQ(st, FrameStatus::kOk) << k;
    EXPECT_EQ(cv::norm(m, in_order[static_cast<size_t>(k)], cv::NORM_INF), 0.0) << "frame " << k;
  }
  FrameStatus st = FrameStatus::kOk;
  std::string why;
  EXPECT_TRUE(src.read(kFrames + 3, &st, &why).empty());
  EXPECT_EQ(st, FrameStatus::kMissing);
  EXPECT_THAT(why, HasSubstr("no frame 15"));

  FrameSource gone = FrameSource::video(dir / "gone.mp4");
  EXPECT_EQ(gone.probe(0), FrameStatus::kMissing);
  EXPECT_TRUE(gone.read(0, &st, &why).empty());
  EXPECT_EQ(st, FrameStatus::kUnreadable);
  EXPECT_THAT(why, AllOf(HasSubstr("gone.mp4"), HasSubstr("cannot open")));
}

// The reader export coco walks the store with: two videos interleaved (as the
// two fisheye cameras' records come), forward gaps read through, a jump back
// seeks; every frame the decoder's own; a buffer of the right size is reused.
TEST(StoredFrameReaderTest, InterleavedVideosReadTheirOwnFramesInAnyOrder) {
  const fs::path dir = test::scratch_dir();
  const fs::path a = write_video(dir);
  fs::create_directories(dir / "b");
  const fs::path b = write_video(dir / "b");
  std::vector<cv::Mat> sequential;
  {
    cv::VideoCapture cap(a.string());
    for (cv::Mat m; cap.read(m);) sequential.push_back(m.clone());
  }
  ASSERT_EQ(static_cast<int>(sequential.size()), kFrames);
  StoredFrameReader reader;
  for (const int k : {0, 1, 3, 4, 9, 10, 2, 2, 11, 5}) {  // gaps of 2 and 5, back to 2, a repeat
    for (const fs::path& video : {a, b}) {
      const cv::Mat m = reader.read(format_frame_path(video, k));
      ASSERT_EQ(m.size(), cv::Size(96, 64)) << video << " " << k;
      EXPECT_EQ(cv::norm(m, sequential[static_cast<size_t>(k)], cv::NORM_INF), 0.0) << video << " frame " << k;
    }
  }
  EXPECT_THAT(message_of([&] { reader.read(format_frame_path(a, kFrames)); }),
              AllOf(HasSubstr(format_frame_path(a, kFrames) + ":"), HasSubstr("no frame 12")));
  std::ofstream(dir / "notes.txt") << "not a video";
  EXPECT_THAT(message_of([&] { reader.read((dir / "notes.txt").string() + "#0"); }),
              AllOf(HasSubstr("notes.txt#0"), HasSubstr("cannot open")));
  // After an error the reader still reads.
  EXPECT_EQ(cv::norm(reader.read(format_frame_path(a, 6)), sequential[6], cv::NORM_INF), 0.0);
  // A still reads as read_frame reads it.
  write_image(dir / "still.png", synthetic_frame(3));
  EXPECT_EQ(cv::norm(reader.read(dir / "still.png"), read_frame(dir / "still.png"), cv::NORM_INF), 0.0);

  FrameSource src = FrameSource::video(a);
  cv::Mat buffer;
  FrameStatus st = FrameStatus::kUnreadable;
  ASSERT_TRUE(src.read_into(0, buffer, &st));
  const uchar* data = buffer.data;
  ASSERT_TRUE(src.read_into(4, buffer, &st));  // read through 1..3
  EXPECT_EQ(buffer.data, data) << "the buffer was reallocated";
  EXPECT_EQ(cv::norm(buffer, sequential[4], cv::NORM_INF), 0.0);
  EXPECT_FALSE(src.read_into(kFrames + 2, buffer, &st));
  EXPECT_TRUE(buffer.empty());
  EXPECT_EQ(st, FrameStatus::kMissing);
}

TEST(FrameSourceTest, ImageSequencesNameTheirFilesAndReportMissingAndUnreadable) {
  const fs::path dir = test::scratch_dir();
  for (int i = 1; i <= 2; ++i) write_image(dir / fmt::format("{:06d}.png", i), synthetic_frame(i));
  std::ofstream(dir / "000003.png") << "not a png";
  FrameSource src = FrameSource::image_sequence(dir / "%06d.png", 1);
  EXPECT_FALSE(src.is_video());
  EXPECT_EQ(src.path_of(0), (dir / "000001.png").string());
  EXPECT_EQ(src.probe(1), FrameStatus::kOk);
  EXPECT_EQ(src.probe(3), FrameStatus::kMissing);
  FrameStatus st = FrameStatus::kMissing;
  EXPECT_EQ(cv::norm(src.read(1, &st), synthetic_frame(2), cv::NORM_INF), 0.0);
  EXPECT_EQ(st, FrameStatus::kOk);
  std::string why;
  EXPECT_TRUE(src.read(2, &st, &why).empty());
  EXPECT_EQ(st, FrameStatus::kUnreadable);
  EXPECT_THAT(why, HasSubstr("000003.png"));
  EXPECT_TRUE(src.read(3, &st, &why).empty());
  EXPECT_EQ(st, FrameStatus::kMissing);
  EXPECT_THAT(why, AllOf(HasSubstr("000004.png"), HasSubstr("no such file")));
  EXPECT_EQ(to_string(FrameStatus::kUnreadable), "unreadable");
}

}  // namespace
}  // namespace egocap
