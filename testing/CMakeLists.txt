# testing: scenes, cameras and renderers that tests/ and bench/ share, without
# GoogleTest (so a benchmark builds them too). Header-only; no stage includes it.
egocap_stage_library(testing DEPS egocap_core egocap_capture egocap_augment egocap_tracker)
