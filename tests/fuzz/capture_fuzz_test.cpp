// Fuzz smoke of capture's readers (tests/fuzz_smoke.h) on the seeds of their
// libFuzzer targets (fuzz/corpus/, tests/fuzz_parsers.h): the session
// manifest (synth's, with and without calibration sequences), board JSON
// (synth's AprilGrid, checkerboard and Kalibr-style boards) and Kalibr's
// target YAML.
#include <fstream>
#include <iterator>

#include <gtest/gtest.h>

#include "tests/fuzz_parsers.h"
#include "tests/fuzz_smoke.h"
#include "tests/test_paths.h"

namespace egocap {
namespace {

TEST(ParserFuzzSmoke, SessionManifestRejectsMutationsWithInputError) {
  fuzz::corpus_dir() = std::filesystem::path(EGOCAP_SOURCE_DIR) / "fuzz/corpus";
  const std::vector<std::string> tokens = {"\"images\": \"a/%d%n.png\"", "\"num_frames\": -1", "%s", "%999999999d",
                                           "\"kind\": \"hand_eye\"", "\"../../x\"", "{}", "[]", "null", "1e999"};
  test::fuzz_smoke("session manifest", fuzz::seeds("session"), 300, tokens, fuzz::fuzz_session);
}

TEST(ParserFuzzSmoke, AFileNameTheFileSystemRefusesIsAnInputError) {
  // Found by the 1-hour fuzz_session run of session 15: a calibration path with
  // a component longer than 255 bytes made std::filesystem::is_regular_file
  // throw filesystem_error (ENAMETOOLONG) out of the manifest reader.
  std::ifstream in(std::filesystem::path(EGOCAP_SOURCE_DIR) / "fuzz/corpus/session/synth_walk_aprilgrid.json");
  ASSERT_TRUE(in);
  std::string manifest((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const std::string long_name(300, 'x');
  const size_t at = manifest.find("calibration/");
  ASSERT_NE(at, std::string::npos);
  manifest.insert(at, long_name + "/");
  try {
    fuzz::fuzz_session(manifest);
    FAIL() << "accepted a 300-byte path component";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("File name too long"), std::string::npos) << e.what();
  }
}

TEST(ParserFuzzSmoke, BoardJsonRejectsMutationsWithInputError) {
  fuzz::corpus_dir() = std::filesystem::path(EGOCAP_SOURCE_DIR) / "fuzz/corpus";
  const std::vector<std::string> tokens = {"\"rows\": 2147483647", "\"cols\": 100000", "\"inner_cols\": 99999",
                                           "\"tag_size_m\": 1e-300", "\"family\": \"tag16h5\"", "-0", "1e308"};
  test::fuzz_smoke("board JSON", fuzz::seeds("board_json"), 300, tokens, fuzz::fuzz_board_json);
}

TEST(ParserFuzzSmoke, KalibrTargetYamlRejectsMutationsWithInputError) {
  fuzz::corpus_dir() = std::filesystem::path(EGOCAP_SOURCE_DIR) / "fuzz/corpus";
  const std::vector<std::string> tokens = {"tagCols: 99999\n", "targetRows: -3\n", "tagSpacing: nan\n", "#", ":",
                                           "target_type: 'circlegrid'\n", "tagSize: 1e400\n"};
  test::fuzz_smoke("Kalibr target YAML", fuzz::seeds("board_kalibr_yaml"), 400, tokens, fuzz::fuzz_board_kalibr_yaml);
}

// Found by the fuzz smoke: a number beyond double's range ("1e999") in any
// JSON file made nlohmann throw out_of_range.406 through read_json_file,
// which caught only its parse_error; every JSON reader passed it on.
TEST(ParserFuzzSmoke, ANumberBeyondDoubleInAJsonFileIsAnInputError) {
  fuzz::corpus_dir() = std::filesystem::path(EGOCAP_SOURCE_DIR) / "fuzz/corpus";
  EXPECT_THROW(fuzz::fuzz_board_json(R"({"type": "checkerboard", "inner_cols": 9, "inner_rows": 6,
                                        "square_size_m": 0.011e3088})"),
               InputError);
  std::string manifest = fuzz::seeds("session").at(0);
  manifest.insert(manifest.find("\"frame_rate_hz\": 30.0") + 21, "e999");
  EXPECT_THROW(fuzz::fuzz_session(manifest), InputError);
}

// Found by the 1-hour fuzz_board_json run: "rows": 4444444442 wrapped to
// 1494771482 in nlohmann's get<int>(), and rows · cols then overflowed an int
// (UBSan). An integer beyond 32 bits and a side beyond 10 000 are InputErrors.
TEST(ParserFuzzSmoke, BoardSidesBeyondAnIntOrTenThousandAreInputErrors) {
  for (const char* rows : {"4444444442", "-4444444442", "1494771482", "10001"}) {
    const std::string board = std::string(R"({"type": "aprilgrid", "family": "tag36h11", "cols": 6, "rows": )") + rows +
                              R"(, "tag_size_m": 0.14, "tag_spacing_m": 0.042, "first_id": 0})";
    try {
      fuzz::fuzz_board_json(board);
      ADD_FAILURE() << "accepted rows " << rows;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find("/rows"), std::string::npos) << e.what();
    }
  }
}

}  // namespace
}  // namespace egocap
