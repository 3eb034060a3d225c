#include <fstream>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/error.h"
#include "core/image_io.h"
#include "test_support.h"

namespace egocap {
namespace {

cv::Mat gradient(int type) {
  cv::Mat m(37, 53, type);
  cv::randu(m, 0, (CV_MAT_DEPTH(type) == CV_16U) ? 65535 : 255);
  return m;
}

TEST(ImageIo, LosslessFormatsRoundTripExactly) {
  const auto dir = test::scratch_dir();
  for (const char* name : {"a.png", "b.tif", "c.tiff"}) {
    for (int type : {CV_8UC1, CV_8UC3, CV_8UC4, CV_16UC1, CV_16UC3}) {
      const cv::Mat img = gradient(type);
      write_image(dir / name, img);
      const cv::Mat back = read_image(dir / name);
      ASSERT_EQ(back.type(), img.type()) << name << " type " << type;
      EXPECT_EQ(cv::norm(back, img, cv::NORM_INF), 0.0) << name << " type " << type;
    }
  }
  // Channel order survives both back ends: pure blue stays blue (BGR).
  cv::Mat blue(8, 8, CV_8UC3, cv::Scalar(255, 0, 0));
  for (const char* name : {"blue.png", "blue.tif", "blue.jpg"}) {
    write_image(dir / name, blue);
    const cv::Vec3b px = read_image(dir / name).at<cv::Vec3b>(4, 4);
    EXPECT_GT(px[0], 240) << name;
    EXPECT_LT(px[2], 15) << name;
  }
}

TEST(ImageIo, ReadIntoReusesAFittingBufferAndGivesReadImagesPixels) {
  const auto dir = test::scratch_dir();
  const cv::Mat img = gradient(CV_8UC3), grey = gradient(CV_8UC1);
  write_image(dir / "a.png", img);
  write_image(dir / "g.png", grey);
  write_image(dir / "t.tif", img);
  cv::Mat buffer(img.rows, img.cols, CV_8UC3, cv::Scalar::all(7));
  const uchar* data = buffer.data;
  read_image_into(dir / "a.png", buffer);
  EXPECT_EQ(buffer.data, data);  // the same memory, decoded into
  EXPECT_EQ(cv::norm(buffer, img, cv::NORM_INF), 0.0);
  read_image_into(dir / "g.png", buffer);  // another type: reallocated, read_image's result
  EXPECT_EQ(buffer.type(), CV_8UC1);
  EXPECT_EQ(cv::norm(buffer, grey, cv::NORM_INF), 0.0);
  read_image_into(dir / "t.tif", buffer);  // OpenImageIO's path
  EXPECT_EQ(cv::norm(buffer, read_image(dir / "t.tif"), cv::NORM_INF), 0.0);
  EXPECT_THROW(read_image_into(dir / "missing.png", buffer), InputError);
  {
    std::ofstream out(dir / "cut.png", std::ios::binary);
    out << "\x89PNG\r\n\x1a\n";
  }
  EXPECT_THROW(read_image_into(dir / "cut.png", buffer), InputError);
}

TEST(ImageIo, SamePixelsSameBytes) {
  const auto dir = test::scratch_dir();
  const cv::Mat img = gradient(CV_8UC3);
  write_image(dir / "1.png", img);
  write_image(dir / "2.png", img);
  auto slurp = [](const std::filesystem::path& p) {
    std::ifstream in(p, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(in), {});
  };
  EXPECT_EQ(slurp(dir / "1.png"), slurp(dir / "2.png"));
}

TEST(ImageIo, CorruptAndMissingFilesAreInputErrors) {
  const auto dir = test::scratch_dir();
  write_image(dir / "good.png", gradient(CV_8UC3));
  {
    std::ifstream in(dir / "good.png", std::ios::binary);
    std::string bytes(std::istreambuf_iterator<char>(in), {});
    std::ofstream(dir / "cut.png", std::ios::binary) << bytes.substr(0, bytes.size() / 3);
    std::ofstream(dir / "text.jpg") << "not an image";
  }
  for (const char* name : {"cut.png", "text.jpg", "missing.png", "missing.tif"}) {
    try {
      read_image(dir / name);
      ADD_FAILURE() << "no error for " << name;
    } catch (const InputError& e) {
      EXPECT_THAT(std::string(e.what()), ::testing::HasSubstr(name));
    }
  }
  EXPECT_THROW(write_image(dir / "x.png", cv::Mat()), InputError);
}

// A damaged PNG gives the workbench's one message and nothing on stderr: libpng,
// under OpenCV's decoder, printed its own "libpng error: Read Error" (or
// "IDAT: CRC error") line first.
TEST(ImageIo, DamagedPngIsOneInputErrorAndLibpngStaysQuiet) {
  const auto dir = test::scratch_dir();
  write_image(dir / "good.png", gradient(CV_8UC3));
  std::string bytes;
  {
    std::ifstream in(dir / "good.png", std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(in), {});
  }
  const size_t idat = bytes.find("IDAT");
  ASSERT_NE(idat, std::string::npos);
  struct Case {
    std::string name, bytes, expected;
  };
  std::string flipped = bytes;
  flipped[idat + 10] = static_cast<char>(flipped[idat + 10] ^ 0x40);
  const std::vector<Case> cases = {
      {"third.png", bytes.substr(0, bytes.size() / 3), "truncated PNG"},
      {"in_idat.png", bytes.substr(0, idat + 20), "truncated PNG: its 'IDAT' chunk"},
      {"no_iend.png", bytes.substr(0, bytes.size() - 12), "before its IEND chunk"},
      {"flipped.png", flipped, "corrupt PNG: the CRC of its 'IDAT' chunk"},
      {"header.png", bytes.substr(0, 8), "truncated PNG"},
  };
  for (const Case& c : cases) {
    std::ofstream(dir / c.name, std::ios::binary) << c.bytes;
    for (const int flags : {int(cv::IMREAD_UNCHANGED), int(cv::IMREAD_GRAYSCALE)}) {
      ::testing::internal::CaptureStderr();
      std::string message;
      try {
        if (flags == cv::IMREAD_UNCHANGED)
          read_image(dir / c.name);
        else
          read_image_opencv(dir / c.name, flags);
      } catch (const InputError& e) {
        message = e.what();
      }
      const std::string err = ::testing::internal::GetCapturedStderr();
      EXPECT_THAT(message, ::testing::AllOf(::testing::HasSubstr(c.name), ::testing::HasSubstr(c.expected))) << c.name;
      EXPECT_EQ(err, "") << c.name;
    }
  }
  // The intact file still reads, through both entry points, as cv::imread does.
  const cv::Mat good = read_image(dir / "good.png");
  EXPECT_EQ(cv::norm(good, cv::imread((dir / "good.png").string(), cv::IMREAD_UNCHANGED), cv::NORM_INF), 0.0);
  const cv::Mat grey = read_image_opencv(dir / "good.png", cv::IMREAD_GRAYSCALE);
  EXPECT_EQ(cv::norm(grey, cv::imread((dir / "good.png").string(), cv::IMREAD_GRAYSCALE), cv::NORM_INF), 0.0);
}

}  // namespace
}  // namespace egocap
