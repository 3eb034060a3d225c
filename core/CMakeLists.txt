# core: geometry, camera models, skeleton and labels, errors, logging, progress.
# Imports nothing of ours. opencv_core is used only for cv::FileStorage (the
# OpenCV YAML/XML calibration files studios deliver), nothing else of OpenCV.
egocap_stage_library(core DEPS Eigen3::Eigen nlohmann_json::nlohmann_json
  spdlog::spdlog fmt::fmt opencv_core OpenImageIO::OpenImageIO Threads::Threads)
