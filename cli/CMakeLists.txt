# cli: the `egocap` binary. Parsing and wiring only; every body lives in a library.
file(GLOB _cli_srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_executable(egocap ${_cli_srcs})
target_include_directories(egocap PRIVATE ${EGOCAP_SOURCE_ROOT})
target_compile_definitions(egocap PRIVATE EGOCAP_VERSION="${PROJECT_VERSION}")
target_link_libraries(egocap PRIVATE egocap_core egocap_storage egocap_tracker
  egocap_capture egocap_synth egocap_annotate egocap_augment egocap_validate egocap_viewer egocap_exports CLI11::CLI11)
egocap_precompile_headers(egocap LIBRARY)
egocap_unity(egocap)
