#include "tracker/detections.h"

#include <fstream>

#include <gtest/gtest.h>

#include "core/error.h"
#include "tests/test_paths.h"

namespace egocap::tracker {
namespace {

namespace fs = std::filesystem;

fs::path write_file(const std::string& name, const std::string& text) {
  const fs::path dir = fs::temp_directory_path() / "egocap_detections_test";
  fs::create_directories(dir);
  const fs::path p = dir / name;
  std::ofstream(p) << text;
  return p;
}

std::string labels_json() {
  std::string out = "[";
  for (int l = 0; l < kNumLabels; ++l) out += (l ? ",\"" : "\"") + std::string(kLabelNames[static_cast<std::size_t>(l)]) + "\"";
  return out + "]";
}

std::string entries_json(int n, double confidence = 0.9) {
  std::string out = "[";
  for (int l = 0; l < n; ++l) out += fmt::format("{}[{}, {}, {}]", l ? "," : "", 100 + l, 200 + l, l == 3 ? 0.0 : confidence);
  return out + "]";
}

/// The message of the InputError `f` throws ("" when it throws none).
template <class F>
std::string error_of(F&& f) {
  try {
    f();
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

TEST(Detections, ReadsJsonAndCsv) {
  const fs::path json = write_file(
      "ok.json", R"({"format": "egocap-detections", "version": 1, "labels": )" + labels_json() +
                     R"(, "frames": [{"frame": 2, "views": {"fisheye_left": )" + entries_json(18) + "}}]}");
  const DetectionSet a = read_detections(json);
  const auto f2 = a.for_frame(2, {"fisheye_left", "fisheye_right"});
  ASSERT_EQ(f2.size(), 2u);
  EXPECT_EQ(f2[0].size(), 17u);  // one label at confidence 0
  EXPECT_TRUE(f2[1].empty());
  EXPECT_EQ(f2[0][0].label, Label::kHead);
  EXPECT_DOUBLE_EQ(f2[0][0].pixel.x(), 100.0);
  EXPECT_DOUBLE_EQ(f2[0][0].confidence, 0.9);
  EXPECT_TRUE(a.for_frame(0, {"fisheye_left"})[0].empty());
  check_detections(a, json, 3, {"fisheye_left", "fisheye_right"});

  const fs::path csv = write_file("ok.csv", "frame,camera,label,u,v,confidence\r\n0,fisheye_right,right_wrist,512.5,700.25,0.75\n\n"
                                            "0,fisheye_right,left_foot,10,20,1\n");
  const DetectionSet b = read_detections(csv);
  const auto f0 = b.for_frame(0, {"fisheye_left", "fisheye_right"});
  ASSERT_EQ(f0[1].size(), 2u);
  EXPECT_EQ(f0[1][0].label, Label::kRightWrist);
  EXPECT_DOUBLE_EQ(f0[1][0].pixel.y(), 700.25);
  EXPECT_EQ(f0[1][1].label, Label::kLeftFoot);
}

TEST(Detections, ClearErrorsNameTheFileAndField) {
  const std::string head = R"({"format": "egocap-detections", "version": 1, "labels": )";
  // A view with the wrong label count.
  const fs::path short_view = write_file(
      "short.json", head + labels_json() + R"(, "frames": [{"frame": 0, "views": {"fisheye_left": )" + entries_json(17) + "}}]}");
  EXPECT_NE(error_of([&] { read_detections(short_view); }).find("expected 18 [u, v, confidence] entries"), std::string::npos)
      << error_of([&] { read_detections(short_view); });
  // A label list that is not EgoCap's.
  const fs::path few = write_file("labels.json", head + R"(["head", "neck"], "frames": []})");
  EXPECT_NE(error_of([&] { read_detections(few); }).find("/labels"), std::string::npos);
  // Frames outside the sequence, unknown cameras.
  const fs::path late = write_file(
      "late.json", head + labels_json() + R"(, "frames": [{"frame": 40, "views": {"fisheye_left": )" + entries_json(18) + "}}]}");
  const DetectionSet set = read_detections(late);
  EXPECT_NE(error_of([&] { check_detections(set, late, 24, {"fisheye_left"}); }).find("frame 40 is outside the sequence (frames 0..23)"),
            std::string::npos);
  EXPECT_NE(error_of([&] { check_detections(set, late, 48, {"fisheye_right"}); }).find("camera 'fisheye_left'"), std::string::npos);
  // CSV: NaN pixel, bad confidence, unknown label, duplicate, bad header.
  const std::string hdr = "frame,camera,label,u,v,confidence\n";
  EXPECT_NE(error_of([&] { read_detections(write_file("nan.csv", hdr + "0,c,neck,nan,3,1\n")); }).find("line 2"), std::string::npos);
  EXPECT_NE(error_of([&] { read_detections(write_file("conf.csv", hdr + "0,c,neck,1,3,1.5\n")); }).find("confidence must be in [0, 1]"),
            std::string::npos);
  EXPECT_NE(error_of([&] { read_detections(write_file("label.csv", hdr + "0,c,nose,1,3,1\n")); }).find("unknown label 'nose'"),
            std::string::npos);
  EXPECT_NE(error_of([&] { read_detections(write_file("dup.csv", hdr + "0,c,neck,1,3,1\n0,c,neck,2,3,1\n")); }).find("a second detection"),
            std::string::npos);
  EXPECT_NE(error_of([&] { read_detections(write_file("hdr.csv", "frame,cam\n")); }).find("expected the header"), std::string::npos);
  EXPECT_NE(error_of([&] { read_detections(write_file("x.txt", "")); }).find(".json or .csv"), std::string::npos);
}

}  // namespace
}  // namespace egocap::tracker
