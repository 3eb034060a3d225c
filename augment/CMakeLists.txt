# augment: matting, compositing, recolouring, jitter, batch rendering.
egocap_stage_library(augment DEPS egocap_core egocap_storage ${OpenCV_LIBS} Threads::Threads)
