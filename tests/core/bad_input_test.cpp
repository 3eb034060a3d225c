// Bad input: every failure is one line naming the file and what is wrong,
// from the library (InputError) and from the CLI (exit code 2).

#include <fstream>
#include <sstream>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/camera_io.h"
#include "core/error.h"
#include "core/json_io.h"
#include "test_support.h"

namespace egocap {
namespace {

using ::testing::AllOf;
using ::testing::HasSubstr;

std::string slurp(const std::filesystem::path& p) {
  std::ifstream in(p);
  return {std::istreambuf_iterator<char>(in), {}};
}

void write(const std::filesystem::path& p, const std::string& text) { std::ofstream(p) << text; }

std::string load_error(const std::filesystem::path& p) {
  try {
    load_camera_file(p);
  } catch (const InputError& e) {
    return e.what();
  }
  ADD_FAILURE() << "no InputError for " << p;
  return {};
}

TEST(BadInput, TruncatedCalibResults) {
  const auto dir = test::scratch_dir();
  const std::string full = slurp(test::data_path("ocam_752x480.txt"));
  const auto cut = full.substr(0, full.find("#affine"));
  write(dir / "calib_results.txt", cut);
  EXPECT_THAT(load_error(dir / "calib_results.txt"),
              AllOf(HasSubstr("calib_results.txt"), HasSubstr("ends inside the affine")));
}

TEST(BadInput, GarbledCalibResults) {
  const auto dir = test::scratch_dir();
  std::string text = slurp(test::data_path("ocam_752x480.txt"));
  text.replace(text.find("294.182260"), 10, "294.18x260");
  write(dir / "calib_results.txt", text);
  EXPECT_THAT(load_error(dir / "calib_results.txt"),
              AllOf(HasSubstr("calib_results.txt"), HasSubstr("line 7"), HasSubstr("'294.18x260' is not a number"),
                    HasSubstr("inverse polynomial")));
}

TEST(BadInput, CountLargerThanData) {
  const auto dir = test::scratch_dir();
  write(dir / "c.txt", "#x\n5 -200 0 0.001\n");
  EXPECT_THAT(load_error(dir / "c.txt"), HasSubstr("direct polynomial"));
}

TEST(BadInput, YamlWithWrongMatrixSize) {
  const auto dir = test::scratch_dir();
  write(dir / "cam.yml",
        "%YAML:1.0\n---\nimage_width: 640\nimage_height: 480\ncamera_matrix: !!opencv-matrix\n"
        "   rows: 3\n   cols: 2\n   dt: d\n   data: [ 500., 0., 0., 500., 0., 0. ]\n");
  EXPECT_THAT(load_error(dir / "cam.yml"),
              AllOf(HasSubstr("cam.yml"), HasSubstr("camera_matrix"), HasSubstr("3x3"), HasSubstr("3x2")));
}

TEST(BadInput, JsonMissingField) {
  const auto dir = test::scratch_dir();
  write(dir / "cam.json", R"({"model": "pinhole", "width": 640, "height": 480, "fx": 500, "cx": 320, "cy": 240})");
  EXPECT_THAT(load_error(dir / "cam.json"), AllOf(HasSubstr("cam.json"), HasSubstr("/fy")));
}

TEST(BadInput, SchemaValidationNamesTheFieldPath) {
  nlohmann::json j = {{"model", "ocamcalib"}, {"width", 1280}, {"height", 1024}, {"pol", {-300.0, 0.0}},
                      {"invpol", {1.0}},      {"center_row", 512}, {"center_col", "left"},
                      {"affine", {{"c", 1}, {"d", 0}, {"e", 0}}}};
  try {
    validate_json(j, "camera-model", "fisheye.json");
    FAIL() << "expected a schema error";
  } catch (const InputError& e) {
    EXPECT_THAT(std::string(e.what()), AllOf(HasSubstr("fisheye.json"), HasSubstr("field /center_col")));
  }
  j["center_col"] = 640.0;
  EXPECT_NO_THROW(validate_json(j, "camera-model", "fisheye.json"));
}

TEST(Cli, CameraProjectUnprojectAndErrors) {
  const auto dir = test::scratch_dir();
  const std::string cli = EGOCAP_CLI;
  const std::string model = test::data_path("ocam_752x480.txt").string();
  write(dir / "points.txt", "# header\n0 0 1\n0.5 0.2 1\n0 0 -1\n");
  auto r = test::run_command(cli + " camera project --model " + model + " < " + (dir / "points.txt").string(), dir);
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("394.552874000 241.800066000"));  // the centre (col, row)
  EXPECT_THAT(r.out, HasSubstr("nan nan"));
  EXPECT_THAT(r.err, HasSubstr("1 of 3"));

  write(dir / "pixels.txt", "394.552874 241.800066\n");
  r = test::run_command(cli + " camera unproject --model " + model + " < " + (dir / "pixels.txt").string(), dir);
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr(" 1.000000000000"));

  write(dir / "bad.txt", "1 2\n");
  r = test::run_command(cli + " camera project --model " + model + " < " + (dir / "bad.txt").string(), dir);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_THAT(r.err, AllOf(HasSubstr("stdin: line 1"), HasSubstr("X Y Z")));

  write(dir / "broken.txt", "#x\n5 -200 0\n");
  r = test::run_command(cli + " camera project --model " + (dir / "broken.txt").string() + " < /dev/null", dir);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_THAT(r.err, HasSubstr("broken.txt"));
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;  // one line

  r = test::run_command(cli + " camera project", dir);
  EXPECT_EQ(r.exit_code, 2);  // bad usage
  r = test::run_command(cli + " --version", dir);
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_THAT(r.out, HasSubstr("egocap "));
}

TEST(Cli, CameraProjectRefusesTheCameraCentre) {
  // (0, 0, 0) has no direction: "nan nan", counted with the other refused
  // points (it printed the principal point before: issue 15, item 8).
  const auto dir = test::scratch_dir();
  const std::string cli = EGOCAP_CLI;
  write(dir / "points.txt", "0 0 0\n0 0 1\n0 0 0\n");
  for (const std::string& model : {test::data_path("ocam_752x480.txt").string(), (dir / "pin.json").string()}) {
    if (model.ends_with(".json"))
      write(dir / "pin.json", R"({"model": "pinhole", "width": 640, "height": 480, "fx": 500, "fy": 500, "cx": 320, "cy": 240})");
    const auto r = test::run_command(cli + " camera project --model " + model + " < " + (dir / "points.txt").string(), dir);
    EXPECT_EQ(r.exit_code, 0) << r.err;
    std::istringstream lines(r.out);
    std::vector<std::string> out;
    for (std::string l; std::getline(lines, l);) out.push_back(l);
    ASSERT_EQ(out.size(), 3u) << r.out;
    EXPECT_EQ(out[0], "nan nan") << model;
    EXPECT_NE(out[1], "nan nan") << model;
    EXPECT_EQ(out[2], "nan nan") << model;
    EXPECT_THAT(r.err, HasSubstr("2 of 3")) << model;
  }
}

TEST(Schemas, WrittenCameraFilesValidateWithPythonJsonschema) {
  const auto dir = test::scratch_dir();
  save_camera_file({"fisheye", load_ocam_txt(test::data_path("ocam_kodak_1440.txt")), std::nullopt},
                   dir / "fisheye.json");
  PinholeCamera pin;
  pin.width = 640;
  pin.height = 480;
  pin.fx = pin.fy = 500;
  pin.cx = 320;
  pin.cy = 240;
  save_camera_file({"cam", pin, Rigid3::identity()}, dir / "cam.json");
  const std::string script =
      "import json,sys,jsonschema\n"
      "schema=json.load(open(sys.argv[1]))\n"
      "for f in sys.argv[2:]: jsonschema.validate(json.load(open(f)), schema)\n";
  write(dir / "check.py", script);
  const auto r = test::run_command("/usr/bin/python3 " + (dir / "check.py").string() + " " +
                                       std::string(EGOCAP_SCHEMA_DIR) + "/camera-model.schema.json " +
                                       (dir / "fisheye.json").string() + " " + (dir / "cam.json").string(),
                                   dir);
  EXPECT_EQ(r.exit_code, 0) << r.err;
}

}  // namespace
}  // namespace egocap
