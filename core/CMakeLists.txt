# core: geometry, camera models, skeleton and labels, errors, logging, progress,
# image and video frame I/O. Imports nothing of ours. Of OpenCV it uses core
# (cv::Mat as the image type, cv::FileStorage for the YAML/XML calibrations
# studios deliver), imgcodecs (PNG/JPEG, measurably faster here than OIIO's;
# OIIO does every other format) and videoio (video frames, frame_source.h).
# zlib (zlib1g-dev, which libpng-dev brings) for the CRCs of a PNG's chunks;
# libdeflate for the fast PNG codec (png_codec.h; libdeflate-dev comes with
# libtiff-dev, a dependency of libopenimageio-dev).
find_package(ZLIB REQUIRED)
find_path(LIBDEFLATE_INCLUDE_DIR libdeflate.h REQUIRED)
find_library(LIBDEFLATE_LIBRARY deflate REQUIRED)
egocap_stage_library(core DEPS Eigen3::Eigen nlohmann_json::nlohmann_json
  spdlog::spdlog fmt::fmt opencv_core opencv_imgcodecs opencv_videoio OpenImageIO::OpenImageIO Threads::Threads ZLIB::ZLIB
  ${LIBDEFLATE_LIBRARY})
target_include_directories(egocap_core PRIVATE ${LIBDEFLATE_INCLUDE_DIR})
# The checkout's absolute paths live in this one generated file only: a
# definition on every object's command line would make each clone of the
# repository miss the compiler cache (ccache hashes the command line).
configure_file(built_in_paths.cpp.in ${CMAKE_CURRENT_BINARY_DIR}/built_in_paths.cpp @ONLY)
target_sources(egocap_core PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/built_in_paths.cpp)
