# augment: matting, compositing, recolouring, jitter, batch rendering.
# opencv_ximgproc (contrib) gives the guided filter used for matte edges and shading.
egocap_stage_library(augment DEPS egocap_core egocap_storage ${OpenCV_LIBS} opencv_ximgproc
  Threads::Threads)
