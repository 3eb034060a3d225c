# viewer: QC reports and the local web viewer.
egocap_stage_library(viewer DEPS egocap_core egocap_storage)
