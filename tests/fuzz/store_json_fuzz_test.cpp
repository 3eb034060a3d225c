// Fuzz smoke of the store's readers of its stored JSON (session manifests,
// camera models and poses, job and sample parameters, body-pose angles and
// settings; tests/fuzz_parsers.h fuzz_store_json), on the seeds of its
// libFuzzer target (fuzz/corpus/store_json: the first byte picks the column
// and whether the columns' CHECKs hold).
#include <gtest/gtest.h>

#include "tests/fuzz_parsers.h"
#include "tests/fuzz_smoke.h"
#include "tests/test_paths.h"

namespace egocap::storage {
namespace {

TEST(ParserFuzzSmoke, StoredJsonReadersRejectMutationsWithInputError) {
  fuzz::corpus_dir() = std::filesystem::path(EGOCAP_SOURCE_DIR) / "fuzz/corpus";
  const std::vector<std::string> tokens = {"\"a\"", "null", "[]", "{}", "1e999", "-1", ",", "\"rotation_wxyz\":",
                                           "\"model\": \"ocamcalib\""};
  test::fuzz_smoke("stored JSON", fuzz::seeds("store_json"), 150, tokens, fuzz::fuzz_store_json);
}

// Found by the fuzzer (fuzz_store_json): body_poses parsed theta_json and
// settings_json with nlohmann's own parse and .at(): a theta array of the
// right length but not numbers (which the column's CHECK lets through), or
// any bad text in a store whose CHECKs were off, threw json exceptions, not
// InputError.
TEST(ParserFuzzSmoke, StoredBodyPoseAnglesThatAreNotNumbersAreAnInputError) {
  fuzz::corpus_dir() = std::filesystem::path(EGOCAP_SOURCE_DIR) / "fuzz/corpus";
  std::string strings = "\x05[";
  for (int k = 0; k < 37; ++k) strings += std::string(k ? "," : "") + "\"a\"";
  strings += "]";
  std::string short_checks_off = "\x85[";
  for (int k = 0; k < 36; ++k) short_checks_off += std::string(k ? "," : "") + "0.0";
  short_checks_off += "]";
  for (const std::string& input : {strings, short_checks_off, std::string("\x86{\"iterations\":"),
                                   std::string("\x85not json")})
    EXPECT_THROW(fuzz::fuzz_store_json(input), InputError) << input;
}

}  // namespace
}  // namespace egocap::storage
