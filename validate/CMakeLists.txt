# validate: the tracker run against the stored labels (track-body), fault detectors, QC verdicts.
egocap_stage_library(validate DEPS egocap_core egocap_storage egocap_tracker)
# The checks' fits (the trimmed spike cubic over every subset, the clock's
# profile) are what the unit tests drive over 100-300 frame sequences: -O2
# under the sanitizers (cmake/EgocapLibrary.cmake), as annotate's and tracker's loops.
egocap_optimise_under_sanitizer(fault_checks.cpp)
