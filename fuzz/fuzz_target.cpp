// One libFuzzer target per entry of tests/fuzz_parsers.h: the executable
// fuzz_<name> is this file compiled with EGOCAP_FUZZ_ENTRY=fuzz_<name>
// (fuzz/CMakeLists.txt). An input is accepted or rejected with
// egocap::InputError; any other exception escapes and aborts, which libFuzzer
// reports as a crash with the input that caused it.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string>

#include "core/json_io.h"
#include "core/log.h"
#include "tests/fuzz_parsers.h"

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  egocap::init_logging("off");  // parsers warn about what they accept; a million warnings slow the run
  // The schemas of this checkout (read_json_file validation), and its seeds.
  setenv("EGOCAP_SCHEMA_DIR", EGOCAP_SCHEMA_DIR_FOR_FUZZ, 0);
  egocap::fuzz::corpus_dir() = EGOCAP_FUZZ_CORPUS_DIR;
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  try {
    egocap::fuzz::EGOCAP_FUZZ_ENTRY(std::string(reinterpret_cast<const char*>(data), size));
  } catch (const egocap::InputError&) {
    // rejected with a message: the contract
  }
  return 0;
}
