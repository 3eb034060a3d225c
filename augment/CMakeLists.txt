# augment: matting, compositing, recolouring, jitter, batch rendering.
# libpng directly for the fast sample PNG writer (png_writer.h); libpng-dev comes
# with libopencv-dev / libopenimageio-dev.
find_package(PNG REQUIRED)
egocap_stage_library(augment DEPS egocap_core egocap_storage ${OpenCV_LIBS} PNG::PNG Threads::Threads)
