# Benchmarks: every bench/*.cpp is one Google Benchmark program bench_<name>.
# Not part of the test suite; bench/run.sh prints the figures.
find_package(benchmark REQUIRED)
file(GLOB _bench_srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
foreach(src ${_bench_srcs})
  get_filename_component(name ${src} NAME_WE)
  add_executable(bench_${name} ${src})
  target_include_directories(bench_${name} PRIVATE ${EGOCAP_SOURCE_ROOT})
  target_link_libraries(bench_${name} PRIVATE egocap_core egocap_storage egocap_tracker
    egocap_capture egocap_synth egocap_annotate egocap_augment egocap_validate egocap_viewer egocap_exports
    ${OpenCV_LIBS} benchmark::benchmark egocap_test_paths)  # tests/test_paths.h
  egocap_precompile_headers(bench_${name} LIBRARY)
endforeach()
