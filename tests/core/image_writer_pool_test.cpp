// core/image_writer_pool.h: every image put is written, with the bytes a
// synchronous write_image_fast gives, before finish() returns; a failed write
// is rethrown by finish() and the next put().
#include <gtest/gtest.h>

#include <fstream>
#include <iterator>

#include <fmt/format.h>

#include "core/error.h"
#include "core/image_writer_pool.h"
#include "core/png_codec.h"
#include "tests/core/test_support.h"

namespace egocap {
namespace {

std::string bytes_of(const std::filesystem::path& p) {
  std::ifstream f(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>()};
}

cv::Mat test_image(int k) {
  cv::Mat m(48, 64, CV_8UC3);
  for (int y = 0; y < m.rows; ++y)
    for (int x = 0; x < m.cols; ++x) m.at<cv::Vec3b>(y, x) = cv::Vec3b(x * 3 + k, y * 5, (x ^ y) + 7 * k);
  return m;
}

TEST(ImageWriterPool, WritesEveryImageWithTheBytesOfASynchronousWrite) {
  const auto dir = test::scratch_dir();
  {
    ImageWriterPool pool(2, 3);  // a queue shorter than the images: put() waits
    for (int k = 0; k < 40; ++k) pool.put(dir / fmt::format("{:02d}.{}", k, k % 4 == 3 ? "jpg" : "png"), test_image(k));
    pool.finish();
    for (int k = 0; k < 40; ++k) {
      const auto name = fmt::format("{:02d}.{}", k, k % 4 == 3 ? "jpg" : "png");
      ASSERT_TRUE(std::filesystem::exists(dir / name)) << name;
      write_image_fast(dir / ("sync_" + name), test_image(k));
      EXPECT_EQ(bytes_of(dir / name), bytes_of(dir / ("sync_" + name))) << name;
    }
    pool.put(dir / "after_finish.png", test_image(0));  // the pool goes on after a finish
  }
  EXPECT_TRUE(std::filesystem::exists(dir / "after_finish.png"));  // the destructor finishes
}

TEST(ImageWriterPool, AFailedWriteIsRethrownAndNamesTheFile) {
  const auto dir = test::scratch_dir();
  ImageWriterPool pool(2, 4);
  pool.put(dir / "ok.png", test_image(1));
  std::ofstream(dir / "a_file") << "not a folder";  // no image can be written under it
  pool.put(dir / "a_file" / "bad.png", test_image(2));
  try {
    pool.finish();
    FAIL() << "finish() did not report the failed write";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("bad.png"), std::string::npos) << e.what();
  }
  EXPECT_THROW(pool.put(dir / "later.png", test_image(3)), Error);
  EXPECT_FALSE(std::filesystem::exists(dir / "later.png"));
  EXPECT_TRUE(std::filesystem::exists(dir / "ok.png"));
}

}  // namespace
}  // namespace egocap
