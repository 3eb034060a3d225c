# egocap_stage_library(<folder> DEPS <targets...>)
# Builds egocap_<folder> from every .cpp in the folder (added files are picked
# up at the next build). A folder with no sources yet is an INTERFACE target,
# so the arrows can be declared before the room is furnished.
function(egocap_stage_library folder)
  cmake_parse_arguments(ARG "" "" "DEPS" ${ARGN})
  file(GLOB _srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
  set(_name egocap_${folder})
  if(_srcs)
    add_library(${_name} STATIC ${_srcs})
    target_include_directories(${_name} PUBLIC ${EGOCAP_SOURCE_ROOT})
    target_link_libraries(${_name} PUBLIC ${ARG_DEPS})
    egocap_precompile_headers(${_name} LIBRARY)
    egocap_unity(${_name})
  else()
    add_library(${_name} INTERFACE)
    target_include_directories(${_name} INTERFACE ${EGOCAP_SOURCE_ROOT})
    target_link_libraries(${_name} INTERFACE ${ARG_DEPS})
  endif()
endfunction()

# egocap_optimise_under_sanitizer(<source files...>)
# Under EGOCAP_SANITIZE the build is -Og (scripts/test.sh: a third less compile
# time than -O1); these files, the pixel and ray loops the unit tests drive,
# are compiled at -O2 there instead (still instrumented: ASan and UBSan check
# optimised code as well). At -Og their Eigen expressions and SIMD kernels are
# not inlined: GirthFit's suite ran 14x its -Werror time under ASan (89 s of
# the sanitizer stage), where other suites run 2-5x. Without the precompiled
# header: GCC compiles the functions a PCH defines (std::vector, Eigen) at the
# optimisation level the PCH was built with (-Og), whatever the file's own.
function(egocap_optimise_under_sanitizer)
  if(EGOCAP_SANITIZE)
    set_property(SOURCE ${ARGN} APPEND PROPERTY COMPILE_OPTIONS -O2)
    set_property(SOURCE ${ARGN} PROPERTY SKIP_PRECOMPILE_HEADERS ON)
  endif()
endfunction()
