cmake_minimum_required(VERSION 3.25)
project(egocap_workbench VERSION 0.1.0 LANGUAGES CXX)

# EgoCap Workbench: one library per stage folder, one `egocap` binary in cli/.
# The dependency arrows of ../shared/DESIGN.md are enforced by the link lines
# below: a stage can only include what it links.

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo)
endif()

option(EGOCAP_WERROR "Treat warnings as errors (CI)" OFF)
option(EGOCAP_SANITIZE "Build with AddressSanitizer + UndefinedBehaviorSanitizer" OFF)
option(EGOCAP_BUILD_BENCH "Build the benchmarks in bench/" ON)
# libFuzzer targets (fuzz/): every library instrumented for coverage and built
# with ASan + UBSan. Clang only; off in the normal build (bench/fuzz.sh).
option(EGOCAP_FUZZ "Build the libFuzzer targets in fuzz/ (clang: -fsanitize=fuzzer,address,undefined)" OFF)

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  # ccache, set up for the precompiled headers (cmake/EgocapPch.cmake).
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CMAKE_CURRENT_SOURCE_DIR}/cmake/compiler_launcher.sh ${CCACHE_PROGRAM})
endif()

# OpenCV 4.6's headers mix enums in arithmetic, which C++20 deprecates.
add_compile_options(-Wall -Wextra -Wpedantic -Wno-deprecated-enum-enum-conversion)
if(EGOCAP_WERROR)
  add_compile_options(-Werror)
endif()
if(EGOCAP_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer
                      -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
  # GCC 12 reports false -Wmaybe-uninitialized inside libstdc++ (<regex>,
  # std::function) when ASan instruments it; GCC's manual warns that
  # -fsanitize=address can cause such false positives.
  add_compile_options(-Wno-maybe-uninitialized)
endif()

if(EGOCAP_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "EGOCAP_FUZZ needs clang (CXX=clang++-14; bench/fuzz.sh sets it up)")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer
                      -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(OpenCV 4.6 REQUIRED COMPONENTS core imgproc imgcodecs videoio calib3d aruco)
find_package(Ceres REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(SQLite3 REQUIRED)
find_package(spdlog REQUIRED)
find_package(fmt REQUIRED)
find_package(CLI11 REQUIRED)
find_package(GTest REQUIRED)
find_package(Threads REQUIRED)
find_package(OpenImageIO REQUIRED)
find_package(httplib QUIET)
find_package(PkgConfig REQUIRED)
# Exports (exports/): HDF5's C library (libhdf5-dev, serial) and libarchive
# (libarchive-dev), through their pkg-config files (CMake's FindHDF5 needs the
# C language enabled to probe the compiler wrapper).
pkg_check_modules(HDF5 REQUIRED IMPORTED_TARGET hdf5)
pkg_check_modules(LIBARCHIVE REQUIRED IMPORTED_TARGET libarchive)
pkg_check_modules(APRILTAG REQUIRED IMPORTED_TARGET apriltag)

# Third-party headers are system headers: their warnings are not ours to fix.
foreach(tgt Eigen3::Eigen ceres nlohmann_json::nlohmann_json)
  if(TARGET ${tgt})
    get_target_property(_inc ${tgt} INTERFACE_INCLUDE_DIRECTORIES)
    if(_inc)
      set_target_properties(${tgt} PROPERTIES INTERFACE_SYSTEM_INCLUDE_DIRECTORIES "${_inc}")
    endif()
  endif()
endforeach()
include_directories(SYSTEM ${OpenCV_INCLUDE_DIRS})

# Every source folder includes as "core/camera.h", "capture/board.h", ...
set(EGOCAP_SOURCE_ROOT ${CMAKE_CURRENT_SOURCE_DIR})
set(EGOCAP_SCHEMA_DIR ${CMAKE_CURRENT_SOURCE_DIR}/schemas)
include(cmake/EgocapPch.cmake)
include(cmake/EgocapUnity.cmake)
include(cmake/EgocapLibrary.cmake)

add_subdirectory(core)
add_subdirectory(storage)
add_subdirectory(tracker)
add_subdirectory(capture)
add_subdirectory(synth)
add_subdirectory(annotate)
add_subdirectory(augment)
add_subdirectory(validate)
add_subdirectory(viewer)
add_subdirectory(exports)
add_subdirectory(cli)

add_subdirectory(testing)

enable_testing()
add_subdirectory(tests)
if(EGOCAP_BUILD_BENCH)
  add_subdirectory(bench)
endif()
if(EGOCAP_FUZZ)
  add_subdirectory(fuzz)
endif()
