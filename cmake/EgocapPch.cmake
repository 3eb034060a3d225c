# Precompiled headers: the third-party headers that nearly every source file
# parses (Eigen, OpenCV, nlohmann-json, fmt, the standard library; GoogleTest
# in the tests) are parsed once per target instead of once per file. Parsing
# them is 3-7 s of each file's 10-25 s compile here. Our own headers stay out:
# editing one must not rebuild the precompiled header.
#
# ccache caches files compiled with a precompiled header only with the
# settings of cmake/compiler_launcher.sh (ccache's manual, "Precompiled
# headers"). Turn it off with
# -DEGOCAP_PCH=OFF to check that every file includes what it uses.
option(EGOCAP_PCH "Precompile the common third-party headers" ON)

set(EGOCAP_PCH_HEADERS
  <algorithm> <array> <cmath> <cstdint> <filesystem> <fstream> <functional> <map> <memory>
  <optional> <random> <set> <span> <sstream> <string> <string_view> <unordered_map> <variant>
  <vector>
  <Eigen/Core> <Eigen/Geometry>
  <opencv2/core.hpp> <opencv2/imgproc.hpp>
  <nlohmann/json.hpp> <fmt/format.h>)

# egocap_precompile_headers(<target> <LIBRARY|TEST> [<extra headers>...]):
# every library, the CLI and the benchmarks use the precompiled header of the
# first library (egocap_core); every test executable that of the first test
# executable, with GoogleTest added. One header for each kind: building one
# costs 8-10 s and 190 MB, as much as a file it would save. GCC accepts a
# header built with other -D flags (Ceres's GLOG_*/GFLAGS_*) or another -O
# level as long as the header does not use them; -Winvalid-pch (CMake's, an
# error under -Werror) says when it does not.
function(egocap_precompile_headers target kind)
  if(NOT EGOCAP_PCH)
    return()
  endif()
  get_property(_host GLOBAL PROPERTY EGOCAP_PCH_HOST_${kind})
  if(_host)
    target_precompile_headers(${target} REUSE_FROM ${_host})
  else()
    target_precompile_headers(${target} PRIVATE ${EGOCAP_PCH_HEADERS} ${ARGN})
    set_property(GLOBAL PROPERTY EGOCAP_PCH_HOST_${kind} ${target})
  endif()
endfunction()
