# augment: matting, compositing, recolouring, jitter, batch rendering.
# libdeflate for the fast PNG codec (png_writer.h); libdeflate-dev comes with
# libtiff-dev (a dependency of libopenimageio-dev).
find_path(LIBDEFLATE_INCLUDE_DIR libdeflate.h REQUIRED)
find_library(LIBDEFLATE_LIBRARY deflate REQUIRED)
egocap_stage_library(augment DEPS egocap_core egocap_storage ${OpenCV_LIBS} ${LIBDEFLATE_LIBRARY} Threads::Threads)
target_include_directories(egocap_augment PRIVATE ${LIBDEFLATE_INCLUDE_DIR})
