// Fuzz smoke of annotate's mocap readers (tests/fuzz_smoke.h): the BVH parser
// on mutations of a real CMU file (tests/annotate/data) and of the BVH synth
// writes, then forward kinematics of every accepted file's first and last
// frame; the position-CSV parser on mutations of a joint-position export.
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <tuple>

#include <gtest/gtest.h>

#include "annotate/bvh.h"
#include "annotate/mocap.h"
#include "tests/fuzz_parsers.h"
#include "tests/fuzz_smoke.h"
#include "tests/test_paths.h"

namespace egocap::annotate {
namespace {

std::string read_file(const std::filesystem::path& p) {
  std::ifstream f(p, std::ios::binary);
  std::ostringstream s;
  s << f.rdbuf();
  return s.str();
}

// A small hierarchy of the kind synth and Captury write: positions on the
// root, ZXY rotations below, an End Site.
constexpr const char* kSmallBvh = R"(HIERARCHY
ROOT Hips
{
  OFFSET 0.0 0.0 0.0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Spine
  {
    OFFSET 0.0 10.0 0.0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT Head
    {
      OFFSET 0.0 20.0 1.0
      CHANNELS 3 Zrotation Xrotation Yrotation
      End Site
      {
        OFFSET 0.0 5.0 0.0
      }
    }
  }
}
MOTION
Frames: 3
Frame Time: 0.02
1.0 90.0 2.0 0.0 0.0 0.0 5.0 0.0 0.0 0.0 10.0 0.0
1.1 90.5 2.0 1.0 0.0 0.0 5.0 0.0 0.0 0.0 10.0 0.0
1.2 91.0 2.0 2.0 0.0 0.0 5.0 0.0 0.0 0.0 10.0 0.0
)";

TEST(MocapFuzzSmoke, BvhParserRejectsMutationsWithInputError) {
  const std::vector<std::string> tokens = {"JOINT X\n{\n", "}\n", "CHANNELS 3 ", "Frames: 99999999999\n",
                                           "Frame Time: 0\n", "OFFSET nan inf 1e308 ", "End Site\n", "-1e400 ",
                                           "CHANNELS 2147483647 ", "MOTION\n", "ROOT R\n"};
  // The units as a lab gives them (CMU's files are in its own unit, the small
  // file in cm); "auto" is exercised by the unit tests.
  for (const auto& [what, text, units] :
       {std::tuple<std::string, std::string, std::string>{
            "BVH (CMU 01_01)",
            read_file(std::filesystem::path(EGOCAP_SOURCE_DIR) / "tests/annotate/data/cmu_01_01_first4.bvh"), "cmu"},
        {"BVH (small, Captury-like)", kSmallBvh, "cm"}}) {
    BvhReadOptions options;
    options.units = units;
    const int accepted = test::fuzz_smoke(what, {text}, 1500, tokens, [&](const std::string& input) {
      const Bvh bvh = parse_bvh(input, "fuzz.bvh", options);
      if (bvh.num_frames > 0) {
        bvh_forward_kinematics(bvh, 0);
        bvh_forward_kinematics(bvh, bvh.num_frames - 1);
      }
    });
    EXPECT_GT(accepted, 0) << what;  // some mutations (a changed digit) are still valid files
  }
}

TEST(MocapFuzzSmoke, PositionCsvParserRejectsMutationsWithInputError) {
  const std::string csv =
      "time,Head_x,Head_y,Head_z,Neck_x,Neck_y,Neck_z,LeftHand_x,LeftHand_y,LeftHand_z\n"
      "0.0,0.1,0.2,1.7,0.1,0.2,1.5,0.4,0.3,1.0\n"
      "0.02,0.11,0.2,1.7,0.1,0.21,1.5,0.41,0.3,1.0\n"
      "0.04,0.12,0.2,1.7,0.1,0.22,1.5,0.42,0.3,1.01\n";
  const std::vector<std::string> tokens = {",", "\n", ",nan", ",1e999", "\r\n", ",,", "time,", "_x", "-"};
  const int accepted = test::fuzz_smoke("position CSV", {csv}, 2500, tokens, [](const std::string& text) {
    parse_position_csv(text, "fuzz.csv");
  });
  EXPECT_GT(accepted, 0);
}

// Mapping JSON (the built-in mappings, schemas/mappings), each bound to the
// synth studio's BVH and to CMU's (tests/fuzz_parsers.h fuzz_mapping).
TEST(MocapFuzzSmoke, MappingJsonRejectsMutationsWithInputError) {
  fuzz::corpus_dir() = std::filesystem::path(EGOCAP_SOURCE_DIR) / "fuzz/corpus";
  const std::vector<std::string> tokens = {"\"offset_m\": [1e308, 0, 0]", "\"head\"", "\"Head\"", "[]", "{}",
                                           "null", "\"between\"", "-1", ","};
  test::fuzz_smoke("mapping JSON", fuzz::seeds("mapping"), 250, tokens, fuzz::fuzz_mapping);
}

}  // namespace
}  // namespace egocap::annotate
