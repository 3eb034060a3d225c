# annotate: mocap readers, skeleton mapping, mocap registration, time sync, projection, visibility.
egocap_stage_library(annotate DEPS egocap_core egocap_storage egocap_tracker)
# Ceres only inside mocap_registration.cpp: PRIVATE, so that its compile
# definitions (GLOG_*, GFLAGS_*) do not reach annotate's users, whose tests
# share one precompiled header (cmake/EgocapPch.cmake).
target_link_libraries(egocap_annotate PRIVATE Ceres::ceres)
# mocap_registration.cpp: its Ceres cost functors (Jets) at -Og made
# MocapRegistration.* 23x slower under ASan than in the -Werror build (58.5 s
# against 2.5 s), the slowest suite of the sanitizer stage.
egocap_optimise_under_sanitizer(occlusion.cpp girth_fit.cpp mocap_registration.cpp)
