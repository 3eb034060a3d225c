# annotate: mocap readers, skeleton mapping, mocap registration, time sync, projection, visibility.
egocap_stage_library(annotate DEPS egocap_core egocap_storage egocap_tracker)
# Ceres only inside mocap_registration.cpp: PRIVATE, so that its compile
# definitions (GLOG_*, GFLAGS_*) do not reach annotate's users, whose tests
# share one precompiled header (cmake/EgocapPch.cmake).
target_link_libraries(egocap_annotate PRIVATE Ceres::ceres)
egocap_optimise_under_sanitizer(occlusion.cpp girth_fit.cpp)
