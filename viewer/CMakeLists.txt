# viewer: QC reports and the local web viewer (`egocap view`, viewer/server.h).
# Uses core, storage and validate (the QC report shows its verdicts and PCK); of third parties cpp-httplib (libcpp-httplib-dev,
# through its pkg-config file) and OpenCV's imgproc for scaling images.
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
egocap_stage_library(viewer DEPS egocap_core egocap_storage egocap_validate opencv_imgproc Threads::Threads)
# Private: viewer/server.h does not include httplib.h, so its -D flags stay off
# the CLI's and the tests' command lines (and their compiler-cache keys).
target_link_libraries(egocap_viewer PRIVATE PkgConfig::HTTPLIB)

# The page's files, compiled in (viewer/web_assets.h).
file(GLOB _web_files CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/web/*)
list(SORT _web_files)
set(_web_cpp ${CMAKE_CURRENT_BINARY_DIR}/web_assets.cpp)
string(JOIN "|" _web_files_arg ${_web_files})
add_custom_command(OUTPUT ${_web_cpp}
  COMMAND ${CMAKE_COMMAND} -DOUT=${_web_cpp} -DFILES=${_web_files_arg} -P ${CMAKE_CURRENT_SOURCE_DIR}/embed_web.cmake
  DEPENDS ${_web_files} ${CMAKE_CURRENT_SOURCE_DIR}/embed_web.cmake
  COMMENT "Embedding viewer/web/ into the viewer" VERBATIM)
target_sources(egocap_viewer PRIVATE ${_web_cpp})
set_source_files_properties(${_web_cpp} PROPERTIES SKIP_PRECOMPILE_HEADERS ON)
