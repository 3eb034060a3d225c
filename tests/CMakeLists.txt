# One GoogleTest executable per module folder: tests/<module>/*_test.cpp.
# Tests find the source tree, the schemas and the built CLI through these
# definitions, so they run from any working directory.
include(GoogleTest)
set(EGOCAP_ALL_LIBS egocap_core egocap_storage egocap_tracker egocap_capture
  egocap_synth egocap_annotate egocap_augment egocap_viewer)
file(GLOB _test_dirs LIST_DIRECTORIES true CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*)
foreach(dir ${_test_dirs})
  if(IS_DIRECTORY ${dir})
    get_filename_component(module ${dir} NAME)
    file(GLOB _srcs CONFIGURE_DEPENDS ${dir}/*_test.cpp)
    if(_srcs)
      add_executable(test_${module} ${_srcs})
      target_include_directories(test_${module} PRIVATE ${EGOCAP_SOURCE_ROOT})
      # A module's tests link that module (and, through it, what it may use),
      # so one stage's tests build while another stage is mid-edit. Folders
      # that are not a stage (e2e/) link everything.
      if(TARGET egocap_${module})
        set(_libs egocap_${module})
      else()
        set(_libs ${EGOCAP_ALL_LIBS})
      endif()
      target_link_libraries(test_${module} PRIVATE ${_libs} ${OpenCV_LIBS}
        GTest::gtest GTest::gtest_main GTest::gmock)
      target_compile_definitions(test_${module} PRIVATE
        EGOCAP_SOURCE_DIR="${EGOCAP_SOURCE_ROOT}"
        EGOCAP_SCHEMA_DIR="${EGOCAP_SCHEMA_DIR}"
        EGOCAP_CLI="$<TARGET_FILE:egocap>"
        EGOCAP_TEST_TMP="${CMAKE_BINARY_DIR}/test-tmp")
      # Tests that drive the CLI (EGOCAP_CLI) need `egocap` built: the full
      # build (scripts/test.sh) builds it; `ninja test_<module> egocap` by hand.
      gtest_discover_tests(test_${module} DISCOVERY_TIMEOUT 60
        PROPERTIES LABELS ${module})
    endif()
  endif()
endforeach()
