# annotate: mocap readers, skeleton mapping, time sync, projection, visibility.
egocap_stage_library(annotate DEPS egocap_core egocap_storage egocap_tracker)
egocap_optimise_under_sanitizer(occlusion.cpp girth_fit.cpp)
