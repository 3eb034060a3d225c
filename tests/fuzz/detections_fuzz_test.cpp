// Fuzz smoke of the detection-file readers (tracker/detections.h) on the
// seeds of their libFuzzer targets (fuzz/corpus/detections_*,
// tests/fuzz_parsers.h): JSON and CSV, then the checks a tracking job runs.
#include <gtest/gtest.h>

#include "tests/fuzz_parsers.h"
#include "tests/fuzz_smoke.h"
#include "tests/test_paths.h"

namespace egocap::tracker {
namespace {

TEST(ParserFuzzSmoke, DetectionsJsonRejectsMutationsWithInputError) {
  fuzz::corpus_dir() = std::filesystem::path(EGOCAP_SOURCE_DIR) / "fuzz/corpus";
  const std::vector<std::string> tokens = {"[1e999, 2, 0.5]", "\"frame\": -2147483649", "\"frame\": 1e30", "[]",
                                           "{}", "null", "\"head\"", "-1"};
  test::fuzz_smoke("detections JSON", fuzz::seeds("detections_json"), 600, tokens, fuzz::fuzz_detections_json);
}

TEST(ParserFuzzSmoke, DetectionsCsvRejectsMutationsWithInputError) {
  fuzz::corpus_dir() = std::filesystem::path(EGOCAP_SOURCE_DIR) / "fuzz/corpus";
  const std::vector<std::string> tokens = {",", "\n", ",nan", ",1e999", "\r\n", "99999999999999999999,", "head",
                                           "fisheye_left", "-"};
  test::fuzz_smoke("detections CSV", fuzz::seeds("detections_csv"), 800, tokens, fuzz::fuzz_detections_csv);
}

}  // namespace
}  // namespace egocap::tracker
