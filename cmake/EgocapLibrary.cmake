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
  else()
    add_library(${_name} INTERFACE)
    target_include_directories(${_name} INTERFACE ${EGOCAP_SOURCE_ROOT})
    target_link_libraries(${_name} INTERFACE ${ARG_DEPS})
  endif()
endfunction()
