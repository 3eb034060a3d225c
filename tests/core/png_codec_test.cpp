// The libdeflate PNG codec of core/png_codec.h against OpenCV's libpng
// codec: the same pixels both ways, for every row filter libpng chooses and
// every fast-path pixel layout; clear errors for corrupt or truncated files.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include <unistd.h>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/png_codec.h"
#include "core/error.h"
#include "core/image_io.h"
#include "tests/test_paths.h"

namespace egocap::augment {
namespace {

namespace fs = std::filesystem;

// Smooth gradients (Sub/Up/Average/Paeth all win somewhere under libpng's
// adaptive filtering) plus noise and flat regions.
cv::Mat test_image(int type, uint64_t seed) {
  cv::Mat m(77, 131, type);
  cv::RNG rng(seed);
  rng.fill(m, cv::RNG::UNIFORM, 0, 256);
  const int ch = m.channels();
  for (int y = 0; y < m.rows; ++y)
    for (int x = 0; x < m.cols; ++x)
      for (int c = 0; c < ch; ++c) {
        uchar& v = m.ptr<uchar>(y)[ch * x + c];
        if (y < 25) v = cv::saturate_cast<uchar>(x * 2 + y * (c + 1));          // gradients
        else if (y < 40) v = static_cast<uchar>(40 * c + 10);                    // flat
        else if (y < 60) v = cv::saturate_cast<uchar>(x + (v & 7));              // gradient + noise
      }
  return m;
}

std::vector<uint8_t> cv_encode(const cv::Mat& m, std::vector<int> params) {
  std::vector<uint8_t> b;
  EXPECT_TRUE(cv::imencode(".png", m, b, params));
  return b;
}

TEST(PngCodec, DecodesWhatLibpngWritesExactly) {
  // level 9 / default strategy: libpng's adaptive filter choice (all five types);
  // level 1 defaults: Sub only; level 0: stored blocks.
  const std::vector<std::vector<int>> settings = {
      {}, {cv::IMWRITE_PNG_COMPRESSION, 9}, {cv::IMWRITE_PNG_COMPRESSION, 0}, {cv::IMWRITE_PNG_COMPRESSION, 3}};
  int n = 0;
  for (int type : {CV_8UC1, CV_8UC3, CV_8UC4})
    for (const auto& s : settings) {
      const cv::Mat m = test_image(type, 7 + n++);
      const std::vector<uint8_t> bytes = cv_encode(m, s);
      cv::Mat fast;
      ASSERT_TRUE(decode_png_fast(bytes.data(), bytes.size(), fast, "t.png")) << type;
      const cv::Mat ref = cv::imdecode(bytes, cv::IMREAD_UNCHANGED);
      ASSERT_EQ(fast.type(), ref.type());
      EXPECT_EQ(cv::norm(fast, ref, cv::NORM_INF), 0.0) << "type " << type << " setting " << n;
      EXPECT_EQ(cv::norm(fast, m, cv::NORM_INF), 0.0);
    }
}

TEST(PngCodec, EncodesWhatLibpngReadsExactly) {
  for (uint64_t seed : {1, 2}) {
    const cv::Mat m = test_image(CV_8UC3, seed);
    std::vector<uint8_t> bytes, again;
    encode_png_fast(m, bytes);
    encode_png_fast(m, again);
    EXPECT_EQ(bytes, again);  // deterministic
    const cv::Mat back = cv::imdecode(bytes, cv::IMREAD_UNCHANGED);
    ASSERT_EQ(back.type(), CV_8UC3);
    EXPECT_EQ(cv::norm(back, m, cv::NORM_INF), 0.0);
    cv::Mat fast;
    ASSERT_TRUE(decode_png_fast(bytes.data(), bytes.size(), fast, "t.png"));
    EXPECT_EQ(cv::norm(fast, m, cv::NORM_INF), 0.0);
  }
  EXPECT_THROW(
      {
        std::vector<uint8_t> b;
        encode_png_fast(cv::Mat(4, 4, CV_8UC1, cv::Scalar(0)), b);
      },
      InputError);
}

// The encoder on the shapes that stress a deflate stream: a single pixel,
// one-pixel columns, all-constant images (long runs), noise (literals only,
// codes near the 15-bit limit), and mixes. Read back by zlib (OpenCV's libpng,
// strict about incomplete codes) and by libdeflate, pixel for pixel.
TEST(PngCodec, RoundTripsEveryShape) {
  std::vector<cv::Mat> images;
  images.push_back(cv::Mat(1, 1, CV_8UC3, cv::Scalar(1, 2, 3)));
  images.push_back(cv::Mat(300, 1, CV_8UC3, cv::Scalar(0, 0, 0)));
  images.push_back(cv::Mat(512, 640, CV_8UC3, cv::Scalar(0, 0, 0)));
  images.push_back(cv::Mat(512, 640, CV_8UC3, cv::Scalar(7, 7, 7)));
  cv::Mat noise(300, 257, CV_8UC3);
  cv::randu(noise, 0, 256);
  images.push_back(noise);
  cv::Mat mix = noise.clone();  // runs of every length 1..300 between noise
  cv::RNG rng(3);
  for (int y = 0; y < mix.rows; ++y) {
    const int len = 1 + y % 257, x0 = rng.uniform(0, mix.cols - len + 1);
    mix.row(y).colRange(x0, x0 + len).setTo(cv::Scalar(y % 3 ? 0 : 200, 5, 5));
  }
  images.push_back(mix);
  cv::Mat skewed(400, 400, CV_8UC3);  // a very skewed byte histogram: long Huffman codes
  for (int y = 0; y < skewed.rows; ++y)
    for (int x = 0; x < skewed.cols; ++x)
      for (int c = 0; c < 3; ++c) {
        const int k = (x * 7 + y * 13 + c) % 4096;
        skewed.ptr<uchar>(y)[3 * x + c] = static_cast<uchar>(k < 4000 ? (x * 3) & 1 : k % 256);
      }
  images.push_back(skewed);
  for (size_t i = 0; i < images.size(); ++i) {
    std::vector<uint8_t> bytes;
    encode_png_fast(images[i], bytes);
    const cv::Mat back = cv::imdecode(bytes, cv::IMREAD_UNCHANGED);
    ASSERT_FALSE(back.empty()) << "image " << i;
    EXPECT_EQ(cv::norm(back, images[i], cv::NORM_INF), 0.0) << "image " << i;
    cv::Mat fast;
    ASSERT_TRUE(decode_png_fast(bytes.data(), bytes.size(), fast, "t.png")) << "image " << i;
    EXPECT_EQ(cv::norm(fast, images[i], cv::NORM_INF), 0.0) << "image " << i;
  }
  // compression as zlib's Z_RLE at level 1 (cv::imencode's defaults): within 3 % on the mixed image
  std::vector<uint8_t> ours, cv_bytes;
  encode_png_fast(mix, ours);
  cv::imencode(".png", mix, cv_bytes);
  EXPECT_NEAR(double(ours.size()), double(cv_bytes.size()), 0.03 * double(cv_bytes.size()));
}

TEST(PngCodec, OtherKindsFallBackAndFilesReadTheSame) {
  const fs::path dir = fs::path(EGOCAP_TEST_TMP) / ("png_codec_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  // 16-bit: not a fast-path kind (decode_png_fast declines), read_image_fast falls back.
  cv::Mat m16(20, 30, CV_16UC3);
  cv::randu(m16, 0, 65535);
  const std::vector<uint8_t> b16 = cv_encode(m16, {});
  cv::Mat out;
  EXPECT_FALSE(decode_png_fast(b16.data(), b16.size(), out, "x"));
  EXPECT_TRUE(out.empty());
  cv::imwrite((dir / "deep.png").string(), m16);
  EXPECT_EQ(cv::norm(read_image_fast(dir / "deep.png"), m16, cv::NORM_INF), 0.0);
  // 8-bit written by core and by write_png_fast: read the same through both readers
  const cv::Mat m = test_image(CV_8UC3, 5);
  write_image(dir / "core.png", m);
  write_png_fast(dir / "fast.png", m);
  for (const char* f : {"core.png", "fast.png"}) {
    EXPECT_EQ(cv::norm(read_image_fast(dir / f), m, cv::NORM_INF), 0.0) << f;
    EXPECT_EQ(cv::norm(read_image(dir / f), m, cv::NORM_INF), 0.0) << f;
  }
  EXPECT_THROW(read_image_fast(dir / "missing.png"), InputError);
  fs::remove_all(dir);
}

TEST(PngCodec, CorruptOrTruncatedIsAnInputError) {
  const std::vector<uint8_t> good = cv_encode(test_image(CV_8UC3, 3), {});
  std::vector<uint8_t> bad = good;
  bad[good.size() / 2] ^= 0x55;  // inside IDAT: the CRC no longer matches
  cv::Mat out;
  try {
    decode_png_fast(bad.data(), bad.size(), out, "frames/000001.png");
    ADD_FAILURE() << "no error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("frames/000001.png"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("CRC"), std::string::npos) << e.what();
  }
  const std::vector<uint8_t> cut(good.begin(), good.begin() + static_cast<long>(good.size() * 2 / 3));
  EXPECT_THROW(decode_png_fast(cut.data(), cut.size(), out, "cut.png"), InputError);
  // not a PNG at all: declined (the caller's fallback reports it)
  const std::vector<uint8_t> text(64, 'x');
  EXPECT_FALSE(decode_png_fast(text.data(), text.size(), out, "x"));
}

}  // namespace
}  // namespace egocap::augment
