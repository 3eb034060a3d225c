// Fuzz smoke of core's calibration readers (tests/fuzz_smoke.h): OCamCalib
// calib_results.txt files (the real ones in tests/core/data) and OpenCV
// FileStorage camera YAML (opencv-doc's left_intrinsics.yml), mutated and read
// through the same loaders a session's lens and camera files go through; an
// accepted lens must also project and unproject.
#include <filesystem>
#include <fstream>
#include <sstream>
#include <unistd.h>

#include <gtest/gtest.h>

#include "core/camera.h"
#include "core/camera_io.h"
#include "tests/fuzz_parsers.h"
#include "tests/fuzz_smoke.h"
#include "tests/test_paths.h"

namespace egocap {
namespace {

namespace fs = std::filesystem;

std::string read_file(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  std::ostringstream s;
  s << f.rdbuf();
  return s.str();
}

fs::path scratch(const std::string& name) {
  const fs::path dir = fs::path(EGOCAP_TEST_TMP) / ("camera_io_fuzz_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  return dir / name;
}

void write_file(const fs::path& p, const std::string& bytes) {
  std::ofstream f(p, std::ios::binary | std::ios::trunc);
  f << bytes;
}

TEST(CameraIoFuzzSmoke, OCamCalibFilesRejectMutationsWithInputError) {
  std::vector<std::string> seeds;
  for (const auto& e : fs::directory_iterator(fs::path(EGOCAP_SOURCE_DIR) / "tests/core/data"))
    if (e.path().extension() == ".txt") seeds.push_back(read_file(e.path()));
  ASSERT_GE(seeds.size(), 6u);
  const fs::path file = scratch("calib_results.txt");
  const std::vector<std::string> tokens = {"\n", " ", "#polynomial coefficients\n", "99999999 ", "-0 ", "nan ",
                                           "1e308 ", "0 0 0 "};
  test::fuzz_smoke("OCamCalib txt", seeds, 400, tokens, [&](const std::string& text) {
    write_file(file, text);
    const OCamCamera cam = load_ocam_txt(file);
    // What a session does with a lens: project a ray, unproject a pixel.
    const auto uv = project(CameraModel(cam), Vec3(0.1, 0.2, 1.0));
    if (uv) unproject(CameraModel(cam), *uv);
  });
  fs::remove_all(file.parent_path());
}

TEST(CameraIoFuzzSmoke, OpenCvCameraYamlRejectsMutationsWithInputError) {
  const fs::path doc = "/usr/share/doc/opencv-doc/examples/data/left_intrinsics.yml";
  ASSERT_TRUE(fs::exists(doc)) << doc << ": Debian's opencv-doc (scripts/setup.sh installs it)";
  const fs::path file = scratch("cam.yml");
  const std::vector<std::string> tokens = {"\n", "rows: 3\n", "cols: 9\n", "dt: d\n", "data: [ ", " ]", "!!opencv-matrix\n",
                                           "%YAML:1.0\n", "image_width: -1\n"};
  test::fuzz_smoke("OpenCV camera YAML", {read_file(doc)}, 800, tokens, [&](const std::string& text) {
    write_file(file, text);
    load_camera_file(file);
  });
  fs::remove_all(file.parent_path());
}

// The workbench's camera JSON (an OCamCalib lens, a named lens with its field
// of view, a pinhole camera with its pose) and OpenCV's XML form of the YAML
// files above: the seeds of their libFuzzer targets (fuzz/corpus/camera_*).
TEST(CameraIoFuzzSmoke, CameraJsonRejectsMutationsWithInputError) {
  fuzz::corpus_dir() = fs::path(EGOCAP_SOURCE_DIR) / "fuzz/corpus";
  const std::vector<std::string> tokens = {"\"width\": 1e10", "\"height\": -1", "\"name\": 7", "[]", "{}", "null",
                                           "\"model\": \"ocamcalib\"", "\"max_angle_rad\": 1e308", "-0"};
  test::fuzz_smoke("camera JSON", fuzz::seeds("camera_json"), 400, tokens, fuzz::fuzz_camera_json);
}

TEST(CameraIoFuzzSmoke, OpenCvCameraXmlRejectsMutationsWithInputError) {
  fuzz::corpus_dir() = fs::path(EGOCAP_SOURCE_DIR) / "fuzz/corpus";
  const std::vector<std::string> tokens = {"<rows>3</rows>", "<cols>9</cols>", "<dt>d</dt>", "<data>", "</data>",
                                           "type_id=\"opencv-matrix\"", "<image_width>-1</image_width>", "<", ">"};
  test::fuzz_smoke("OpenCV camera XML", fuzz::seeds("camera_xml"), 400, tokens, fuzz::fuzz_camera_xml);
}

// Found by the libFuzzer targets (bench/fuzz.sh), each a regression case:
//   - fuzz_ocam_txt: an image size of 1.1e80 was cast to int (undefined
//     behaviour, UBSan's "outside the range of representable values");
//   - fuzz_camera_json: a number beyond double's range ("1e999") threw
//     nlohmann's out_of_range through read_json_file; a width of 2^32 + 1
//     was read as 1;
//   - fuzz_camera_xml: NUL bytes in an XML camera file, or a file that ends
//     inside a tag, crashed OpenCV 4.6's XML parser (SEGV in
//     cv::FileStorage::open);
//   - fuzz_camera_yaml: OpenCV's YAML parser threw std::length_error, which
//     only cv::Exception was caught for;
//   - fuzz_camera_json: a file holding a number threw nlohmann's type_error;
//   - fuzz_camera_yaml: lines on which OpenCV's YAML parser never returns.
TEST(CameraIoFuzzSmoke, InputsTheFuzzersFoundAreInputErrors) {
  fuzz::corpus_dir() = fs::path(EGOCAP_SOURCE_DIR) / "fuzz/corpus";
  std::string ocam = fuzz::seeds("ocam_txt").at(0);  // ocam_752x480.txt: "480 752" is its last block
  ASSERT_NE(ocam.rfind("480 752"), std::string::npos);
  ocam.replace(ocam.rfind("480 752"), 7, "1.11111e+80 752");
  EXPECT_THROW(fuzz::fuzz_ocam_txt(ocam), InputError);
  EXPECT_THROW(fuzz::fuzz_camera_json(R"({"model": "pinhole", "width": 640, "height": 480, "fx": 1.8668e6505,
                                         "fy": 500, "cx": 320, "cy": 240})"),
               InputError);
  EXPECT_THROW(fuzz::fuzz_camera_json(R"({"model": "pinhole", "width": 4294967297, "height": 480, "fx": 500,
                                         "fy": 500, "cx": 320, "cy": 240})"),
               InputError);
  std::string xml = fuzz::seeds("camera_xml").at(1);  // synth_cam00.xml
  ASSERT_NE(xml.find("type_id=\""), std::string::npos);
  xml.replace(xml.find("type_id=\"") + 8, 0, std::string(59, '\0'));
  EXPECT_THROW(fuzz::fuzz_camera_xml(xml), InputError);
  // A file that ends inside a tag: OpenCV's XML parser read a null pointer.
  for (const char* truncated : {"<?xml l=", "<?xml version=\"1.0\"?>\n<opencv_storage>\n<camera_matrix type_id=",
                                "<?xml version=\"1.0\"?>\n<opencv_storage>\n<!-- a comment"})
    EXPECT_THROW(fuzz::fuzz_camera_xml(truncated), InputError) << truncated;
  // OpenCV's YAML parser let a std::length_error through (a key ":cols").
  std::string yaml = fuzz::seeds("camera_yaml").at(1);  // synth_cam00.yml
  ASSERT_NE(yaml.find("   cols: 3"), std::string::npos);
  yaml.replace(yaml.find("   cols: 3"), 10, "   :cols: 3");
  EXPECT_THROW(fuzz::fuzz_camera_yaml(yaml), InputError);
  // Lines on which OpenCV 4.6's YAML parser never returns (the fuzzer's
  // 116-byte input, fuzz/known/opencv_yaml_hang.yml, reduced to 19 bytes):
  // refused before OpenCV reads them.
  for (const char* hang : {"%YAML:1.\n c:4\n4#e-\n", "%YAML:1.0\n c:4\nx# -\n"}) {
    try {
      fuzz::fuzz_camera_yaml(hang);
      ADD_FAILURE() << "accepted: " << hang;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find("line 3: expected `key: value`"), std::string::npos) << e.what();
    }
  }
  // The campaign's second hang (62 bytes, reduced to 20): the same dedent, with a colon.
  for (const char* hang : {"%YAML:1.\n   t:d\ne: -\n", "%YAML:1.0\n   t: d\ne: - 5\n",
                           "%YAML:1.0%YAMo d\xe5t: d\n\n   col  c\xefls: 3\n   dt: d\n  me: -5  c]\n\n"}) {
    try {
      fuzz::fuzz_camera_yaml(hang);
      ADD_FAILURE() << "accepted: " << hang;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find("less than the first key"), std::string::npos) << e.what();
    }
  }
  // The campaign's third hang (74 bytes, fuzz/known/opencv_yaml_hang3.yml,
  // reduced to 28): lines that only start with dashes, read as document
  // markers. Markers and list items end at a blank; "-n: 1" is no key.
  for (const char* hang : {"%YAML:1.0\n----n: 1.0\n----\n", "%YAML:1.0\n----nnnnidth: 1.0\n----28\n",
                           "%YAML:1.0\n-n: 1.0\n"}) {
    try {
      fuzz::fuzz_camera_yaml(hang);
      ADD_FAILURE() << "accepted: " << hang;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find("line 2: expected `key: value`"), std::string::npos) << e.what();
    }
  }
  // The fourth (72 bytes, fuzz/known/opencv_yaml_hang4.yml, reduced to 21): an
  // indented mapping, then a second document whose first line is a list item.
  for (const char* hang : {"%YAML:1.0\n  x: 1\n---\n  -\n", "%YAML:1.0\n x: 1\n---\n - 1\n",
                           "%YAML:1.0\n---\n  x:1\n---\n  -\n  a:1\n---\n  L:0\n"}) {
    try {
      fuzz::fuzz_camera_yaml(hang);
      ADD_FAILURE() << "accepted: " << hang;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find("a second YAML document"), std::string::npos) << e.what();
    }
  }
  for (const char* known : {"opencv_yaml_hang.yml", "opencv_yaml_hang3.yml", "opencv_yaml_hang4.yml"}) {
    std::ifstream in(fs::path(EGOCAP_SOURCE_DIR) / "fuzz/known" / known, std::ios::binary);
    ASSERT_TRUE(in) << known;
    EXPECT_THROW(fuzz::fuzz_camera_yaml(std::string(std::istreambuf_iterator<char>(in), {})), InputError) << known;
  }
  // A camera JSON file holding a number, not an object: nlohmann's type_error from j.value().
  EXPECT_THROW(fuzz::fuzz_camera_json("77777777777"), InputError);
  // ... and a "name" that is a number: nlohmann's type_error from j.value("name", ...).
  EXPECT_THROW(fuzz::fuzz_camera_json(R"({"name": 5, "model": {"model": "pinhole", "width": 640, "height": 480,
                                         "fx": 500, "fy": 500, "cx": 320, "cy": 240}})"),
               InputError);
}

}  // namespace
}  // namespace egocap
