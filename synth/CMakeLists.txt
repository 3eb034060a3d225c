# synth: the software studio (uses the tracker's renderer and capture's boards).
egocap_stage_library(synth DEPS egocap_core egocap_storage egocap_tracker egocap_capture ${OpenCV_LIBS})
