# Tests: GoogleTest executables in tiers, synth sessions as CTest fixtures.
#
# Tiers are ctest labels, and a test file's name says its tier:
#   <name>_test.cpp           unit        seconds each; also run under ASan + UBSan
#   <name>_fuzz_test.cpp      fuzz-smoke  parsers on mutated input, bounded; also under ASan + UBSan
#   <name>_e2e_test.cpp       e2e         synth sessions and the CLI end to end
#   <name>_browser_test.cpp   browser     headless Chromium
#   <name>_cluster_test.cpp   cluster     a one-node Slurm cluster
# tests/e2e/ holds the cross-stage end-to-end tests: every file there is e2e.
# One executable per module folder and tier: test_<module> (unit) and
# test_<module>_<tier>; each test is labelled with its tier, so `ctest -L unit`
# or `ctest -L e2e` selects one (a module's: the executable, or `ctest -R Suite`).
# A unit or fuzz-smoke ctest test is one GoogleTest suite, `Suite.*`, run in
# one process (tests/gtest_suites.cmake); an e2e one is one GoogleTest test.
#
# The tests find the checkout, the schemas, the built CLI and their scratch
# folder through tests/test_paths.h, defined in one generated file.
include(GoogleTest)
set(EGOCAP_ALL_LIBS egocap_core egocap_storage egocap_tracker egocap_capture
  egocap_synth egocap_annotate egocap_augment egocap_validate egocap_viewer egocap_exports)
set(EGOCAP_TEST_TIERS fuzz e2e browser cluster)
set(EGOCAP_FIXTURE_DIR ${CMAKE_BINARY_DIR}/test-tmp/fixtures)

configure_file(test_paths.cpp.in ${CMAKE_CURRENT_BINARY_DIR}/test_paths.cpp.configured @ONLY)
file(GENERATE OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/test_paths.cpp
  INPUT ${CMAKE_CURRENT_BINARY_DIR}/test_paths.cpp.configured)
add_library(egocap_test_paths STATIC ${CMAKE_CURRENT_BINARY_DIR}/test_paths.cpp)
target_include_directories(egocap_test_paths PUBLIC ${EGOCAP_SOURCE_ROOT})

# Targets of the tiers that the sanitizer stage builds (scripts/test.sh).
add_custom_target(tests_sanitized)

# ------------------------------------------------------------------ fixtures
# egocap_synth_fixture(<name> <egocap synth options...>): a CTest fixture
# setup test, fixture.<name>, that makes ${EGOCAP_FIXTURE_DIR}/<name> a session
# of `egocap synth <options>` (tests/synth_fixture.cmake). It is rendered once
# per build and reused while its key is the same: a hash of the options and
# of every source file the rendered bytes depend on (synth/, tracker/, core/,
# capture/board.*, capture/session.*, cli/cmd_synth.cpp), hashed at build time
# (renderer_key.cmake) so that the key matches the egocap that renders. With
# EGOCAP_FIXTURE_CACHE set (scripts/test.sh sets it), sessions live there and
# are shared by every build and clone; the key keeps that safe.
set(EGOCAP_RENDERER_KEY ${CMAKE_CURRENT_BINARY_DIR}/renderer.sha256)
file(GLOB_RECURSE _renderer_sources CONFIGURE_DEPENDS LIST_DIRECTORIES false
  ${EGOCAP_SOURCE_ROOT}/synth/* ${EGOCAP_SOURCE_ROOT}/tracker/* ${EGOCAP_SOURCE_ROOT}/core/*
  ${EGOCAP_SOURCE_ROOT}/capture/board.* ${EGOCAP_SOURCE_ROOT}/capture/session.*)
add_custom_command(OUTPUT ${EGOCAP_RENDERER_KEY}
  COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${EGOCAP_SOURCE_ROOT} -DOUT=${EGOCAP_RENDERER_KEY}
    -P ${CMAKE_CURRENT_SOURCE_DIR}/renderer_key.cmake
  DEPENDS ${_renderer_sources} ${EGOCAP_SOURCE_ROOT}/cli/cmd_synth.cpp ${CMAKE_CURRENT_SOURCE_DIR}/renderer_key.cmake
  COMMENT "Hashing the renderer's sources for the synth fixtures' key")
add_custom_target(egocap_renderer_key ALL DEPENDS ${EGOCAP_RENDERER_KEY})

function(egocap_synth_fixture name)
  string(JOIN " " _options ${ARGN})
  add_test(NAME fixture.${name}
    COMMAND ${CMAKE_COMMAND} -DEGOCAP=$<TARGET_FILE:egocap> -DNAME=${name} "-DOPTIONS=${_options}"
      -DRENDERER_KEY=${EGOCAP_RENDERER_KEY} -DFIXTURE_DIR=${EGOCAP_FIXTURE_DIR}
      -P ${CMAKE_CURRENT_SOURCE_DIR}/synth_fixture.cmake)
  set_tests_properties(fixture.${name} PROPERTIES FIXTURES_SETUP ${name} LABELS "fixture;e2e" TIMEOUT 1800)
endfunction()

# The executables that read fixtures: each requires one fixture named after
# itself, which every fixture it reads sets up too (several setup tests may
# serve one fixture). One name per executable because gtest_discover_tests
# passes its PROPERTIES through a flattened list: a list-valued property (two
# fixtures, two labels) arrives split.
function(egocap_fixtures_for target)
  foreach(name ${ARGN})
    set_property(TEST fixture.${name} APPEND PROPERTY FIXTURES_SETUP ${target})
  endforeach()
endfunction()

# Capture sessions of 3 walk frames, 8 static cameras at the studio's
# 1280x1024 (at 640x512 the rig board's tags are ~1 px per bit): rig-pose
# accuracy, detection, guided corners, resume, annotate end to end.
foreach(board aprilgrid checkerboard)
  foreach(seed 1 2)
    egocap_synth_fixture(walk-${board}-s${seed} --board ${board} --seed ${seed} --frames 3 --calib-frames 0
      --resolution 1280x1024 --threads 2)
    # Hand-eye sequences only (16 frames): calibrate rig, arm occlusion, single view.
    egocap_synth_fixture(handeye-${board}-s${seed} --board ${board} --seed ${seed} --frames 1 --calib-frames 16
      --sequences hand_eye --resolution 1280x1024 --threads 2)
  endforeach()
endforeach()
# Kalibr-style grids (2-bit borders, spacing 0.3, corner squares): rig-pose accuracy.
egocap_synth_fixture(walk-kalibr-s1 --board kalibr --seed 1 --frames 3 --calib-frames 0
  --resolution 1280x1024 --threads 2)
# A lens calibration sequence and one walk frame: image circle end to end.
egocap_synth_fixture(lens-aprilgrid-s1 --board aprilgrid --seed 1 --frames 1 --calib-frames 16
  --sequences capture,fisheye_calibration --resolution 1280x1024 --threads 2)
# Fisheye calibration sequences of 40 frames (2 static cameras: their views
# are not rendered for this sequence, but the studio needs >= 2).
foreach(seed 1 2 3)
  egocap_synth_fixture(fisheye-s${seed}-640x512 --board aprilgrid --seed ${seed} --frames 1 --calib-frames 40
    --cameras 2 --sequences fisheye_calibration --resolution 640x512 --threads 2)
endforeach()
egocap_synth_fixture(fisheye-s1-1280x1024 --board aprilgrid --seed 1 --frames 1 --calib-frames 40
  --cameras 2 --sequences fisheye_calibration --resolution 1280x1024 --threads 2)

# 40 walk frames at 640x512, checkerboard: kill and resume (tests/e2e).
egocap_synth_fixture(kill-checkerboard-s1 --board checkerboard --seed 1 --frames 40 --calib-frames 0
  --resolution 640x512 --threads 2)

# 40 walk frames at 640x512, checkerboard, noise-free mocap whose world is
# turned 30 degrees and shifted and whose clock runs 0.42 s ahead: the mocap
# registration end to end (tests/e2e/register_mocap_test.cpp).
egocap_synth_fixture(mocapreg-checkerboard-s3 --board checkerboard --seed 3 --frames 40 --calib-frames 0
  --resolution 640x512 --threads 2 --mocap-noise 0 --mocap-world-yaw 30 --mocap-world-shift 0.6,-0.4,0.05
  --mocap-offset 0.42)

# A studio calibration take of 30 frames (the AprilGrid studio board carried
# through the volume), 1280x1024 (at 640x512 the ring's poses come out 4-5 mm
# off): calibrate studio, then track-rig with its cameras on walk-aprilgrid-s1,
# the same studio (tests/capture/calibrate_studio_e2e_test.cpp).
egocap_synth_fixture(studio-aprilgrid-s1 --board aprilgrid --seed 1 --frames 1 --calib-frames 0
  --studio-calib-frames 30 --sequences studio_calibration --resolution 1280x1024 --threads 2)

# Which fixtures each executable's tests read (all of its tests wait for them).
egocap_fixtures_for(test_capture_e2e
  walk-aprilgrid-s1 walk-aprilgrid-s2 walk-checkerboard-s1 walk-checkerboard-s2 walk-kalibr-s1
  handeye-aprilgrid-s1 handeye-aprilgrid-s2 handeye-checkerboard-s1 handeye-checkerboard-s2
  fisheye-s1-640x512 fisheye-s2-640x512 fisheye-s3-640x512 fisheye-s1-1280x1024 studio-aprilgrid-s1
  lens-aprilgrid-s1)
egocap_fixtures_for(test_annotate_e2e
  walk-aprilgrid-s1 walk-aprilgrid-s2 walk-checkerboard-s1 walk-checkerboard-s2 lens-aprilgrid-s1)
egocap_fixtures_for(test_e2e kill-checkerboard-s1 mocapreg-checkerboard-s3)
egocap_fixtures_for(test_storage_cluster kill-checkerboard-s1)
egocap_fixtures_for(test_validate_e2e walk-aprilgrid-s1)
egocap_fixtures_for(test_exports_e2e walk-aprilgrid-s1)
egocap_fixtures_for(test_viewer_browser walk-aprilgrid-s1 kill-checkerboard-s1)
set(EGOCAP_FIXTURE_USERS test_capture_e2e test_annotate_e2e test_e2e test_validate_e2e test_exports_e2e
  test_viewer_browser test_storage_cluster)

# ----------------------------------------------------------------- executables
function(egocap_test_executable target module tier)
  add_executable(${target} ${ARGN})
  # A module's tests link that module (and, through it, what it may use), so
  # one stage's tests build while another stage is mid-edit. Folders that are
  # not a stage (e2e/) link everything.
  if(TARGET egocap_${module})
    set(_libs egocap_${module})
  else()
    set(_libs ${EGOCAP_ALL_LIBS})
  endif()
  target_link_libraries(${target} PRIVATE egocap_test_paths ${_libs} ${OpenCV_LIBS}
    GTest::gtest GTest::gtest_main GTest::gmock)
  # -O1: the work a test drives runs in the libraries, built as configured;
  # the test's own code (hundreds of EXPECT macros per file) compiles in about
  # half the time of -O2 -g (tests/annotate/labels_test.cpp: 20.5 s -> 12 s).
  # A sanitizer build keeps its configured level (scripts/test.sh: -Og).
  if(NOT EGOCAP_SANITIZE)
    target_compile_options(${target} PRIVATE -O1)
  endif()
  egocap_precompile_headers(${target} TEST <gtest/gtest.h> <gmock/gmock.h>)
  egocap_unity(${target})
  # Tests that drive the CLI need `egocap`: build it with any test target.
  add_dependencies(${target} egocap)
  if(tier STREQUAL "unit" OR tier STREQUAL "fuzz-smoke")
    # Short tests: one ctest test per suite (tests/gtest_suites.cmake). They
    # read no fixture: a fixture user is an e2e executable.
    if(target IN_LIST EGOCAP_FIXTURE_USERS)
      message(FATAL_ERROR "${target}: a ${tier} executable cannot read synth fixtures; move its tests to an *_e2e_test.cpp")
    endif()
    egocap_gtest_suites(${target} ${tier})
    add_dependencies(tests_sanitized ${target})
  else()
    set(_properties LABELS ${tier})
    if(target IN_LIST EGOCAP_FIXTURE_USERS)
      list(APPEND _properties FIXTURES_REQUIRED ${target})
    endif()
    # Long tests, each worth its own process and its own line in the report.
    # They keep ctest's default order: started first (COST 100), the runs
    # took 5-18 % longer, though not on an idle machine.
    gtest_discover_tests(${target} DISCOVERY_TIMEOUT 60 PROPERTIES ${_properties})
  endif()
endfunction()

# egocap_gtest_suites(<target> <label>): after each build of <target>, list
# its suites and add one ctest test per suite (tests/gtest_suites.cmake),
# read by ctest through the directory's TEST_INCLUDE_FILES as
# gtest_discover_tests does.
function(egocap_gtest_suites target label)
  set(_suites ${CMAKE_CURRENT_BINARY_DIR}/${target}_suites.cmake)
  add_custom_command(TARGET ${target} POST_BUILD
    COMMAND ${CMAKE_COMMAND} -DEXECUTABLE=$<TARGET_FILE:${target}> -DLABEL=${label}
      -DOUT=${_suites} -P ${CMAKE_CURRENT_SOURCE_DIR}/gtest_suites.cmake
    BYPRODUCTS ${_suites} VERBATIM)
  set(_include ${CMAKE_CURRENT_BINARY_DIR}/${target}_suites_include.cmake)
  file(WRITE ${_include}
    "if(EXISTS \"${_suites}\")\n  include(\"${_suites}\")\n"
    "else()\n  add_test(${target}_NOT_BUILT ${target}_NOT_BUILT)\nendif()\n")
  set_property(DIRECTORY APPEND PROPERTY TEST_INCLUDE_FILES ${_include})
endfunction()

file(GLOB _test_dirs LIST_DIRECTORIES true CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*)
foreach(dir ${_test_dirs})
  if(NOT IS_DIRECTORY ${dir})
    continue()
  endif()
  get_filename_component(module ${dir} NAME)
  file(GLOB _srcs CONFIGURE_DEPENDS ${dir}/*_test.cpp)
  if(NOT _srcs)
    continue()
  endif()
  if(module STREQUAL "e2e")
    egocap_test_executable(test_e2e e2e e2e ${_srcs})
    continue()
  endif()
  foreach(tier ${EGOCAP_TEST_TIERS})
    list(FILTER _srcs EXCLUDE REGEX "_${tier}_test\\.cpp$")
  endforeach()
  if(_srcs)
    egocap_test_executable(test_${module} ${module} unit ${_srcs})
  endif()
  foreach(tier ${EGOCAP_TEST_TIERS})
    file(GLOB _tier_srcs CONFIGURE_DEPENDS ${dir}/*_${tier}_test.cpp)
    if(_tier_srcs)
      set(_label ${tier})
      if(tier STREQUAL "fuzz")
        set(_label fuzz-smoke)
      endif()
      egocap_test_executable(test_${module}_${tier} ${module} ${_label} ${_tier_srcs})
    endif()
  endforeach()
endforeach()

# The include graph matches each library's DEPS (scripts/check_includes.py):
# a room that includes another room's header must link it, and the rooms'
# DEPS have no cycle. Seconds; in the unit tier.
add_test(NAME IncludeGraph COMMAND /usr/bin/python3 ${EGOCAP_SOURCE_ROOT}/scripts/check_includes.py ${EGOCAP_SOURCE_ROOT})
set_tests_properties(IncludeGraph PROPERTIES LABELS unit)

# Truth only compares: no stage, the CLI or the demo's pipeline reads synth's
# truth/ but the places scripts/check_truth_reads.py lists (issue 20). Seconds; in the unit tier.
add_test(NAME TruthReads COMMAND /usr/bin/python3 ${EGOCAP_SOURCE_ROOT}/scripts/check_truth_reads.py ${EGOCAP_SOURCE_ROOT})
set_tests_properties(TruthReads PROPERTIES LABELS unit)
