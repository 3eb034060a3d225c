# libFuzzer targets (EGOCAP_FUZZ=ON, clang; bench/fuzz.sh builds and runs
# them): one executable fuzz_<name> per reader of outside data, each a
# LLVMFuzzerTestOneInput over one entry of tests/fuzz_parsers.h, the same
# entries the CI's fuzz-smoke tier (tests/fuzz/, tests/core, tests/annotate)
# drives with deterministic mutations. Seeds: fuzz/corpus/<name>/ (real files of each
# format; tests/fuzz_parsers.h names their sources).
# (one line: bench/fuzz.sh reads it)
set(EGOCAP_FUZZ_TARGETS bvh mocap_csv mapping ocam_txt camera_json camera_yaml camera_xml session board_json board_kalibr_yaml detections_json detections_csv png store_json)
add_custom_target(fuzz_all)
foreach(name ${EGOCAP_FUZZ_TARGETS})
  add_executable(fuzz_${name} fuzz_target.cpp)
  target_compile_definitions(fuzz_${name} PRIVATE EGOCAP_FUZZ_ENTRY=fuzz_${name}
    "EGOCAP_SCHEMA_DIR_FOR_FUZZ=\"${EGOCAP_SCHEMA_DIR}\""
    "EGOCAP_FUZZ_CORPUS_DIR=\"${CMAKE_CURRENT_SOURCE_DIR}/corpus\"")
  target_link_libraries(fuzz_${name} PRIVATE egocap_core egocap_storage egocap_tracker egocap_capture
    egocap_annotate egocap_augment)
  target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
  add_dependencies(fuzz_all fuzz_${name})
endforeach()
