# capture: manifests, boards, detection, triangulation, rig pose, calibration.
egocap_stage_library(capture DEPS egocap_core egocap_storage ${OpenCV_LIBS} Ceres::ceres PkgConfig::APRILTAG)
