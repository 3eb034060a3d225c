// Fuzz smoke of the workbench's own PNG decoder (core/png_codec.h,
// decode_png_fast: it parses untrusted images itself) on the seeds of its
// libFuzzer target (fuzz/corpus/png: small PNGs of every colour type it
// takes, every row filter; tests/fuzz_parsers.h).
#include <gtest/gtest.h>

#include "tests/fuzz_parsers.h"
#include "tests/fuzz_smoke.h"
#include "tests/test_paths.h"

namespace egocap::augment {
namespace {

TEST(ParserFuzzSmoke, PngFastDecoderRejectsMutationsWithInputError) {
  fuzz::corpus_dir() = std::filesystem::path(EGOCAP_SOURCE_DIR) / "fuzz/corpus";
  const std::vector<std::string> tokens = {std::string("\0\0\0\0IEND\xae\x42\x60\x82", 12),
                                           std::string("\x7f\xff\xff\xff", 4), std::string("\0\0\0\0", 4), "IDAT",
                                           "IHDR", std::string("\x08\x06\0\0\0", 5)};
  test::fuzz_smoke("PNG (decode_png_fast)", fuzz::seeds("png"), 250, tokens, fuzz::fuzz_png);
}

}  // namespace
}  // namespace egocap::augment
