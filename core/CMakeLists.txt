# core: geometry, camera models, skeleton and labels, errors, logging, progress.
# Imports nothing of ours. Of OpenCV it uses core (cv::Mat as the image type,
# cv::FileStorage for the YAML/XML calibrations studios deliver) and imgcodecs
# (PNG/JPEG, measurably faster here than OIIO's; OIIO does every other format).
# zlib (zlib1g-dev, which libpng-dev brings) for the CRCs of a PNG's chunks.
find_package(ZLIB REQUIRED)
egocap_stage_library(core DEPS Eigen3::Eigen nlohmann_json::nlohmann_json
  spdlog::spdlog fmt::fmt opencv_core opencv_imgcodecs OpenImageIO::OpenImageIO Threads::Threads ZLIB::ZLIB)
