# validate: the tracker run against the stored labels (track-body), fault detectors, QC verdicts.
egocap_stage_library(validate DEPS egocap_core egocap_storage egocap_tracker)
