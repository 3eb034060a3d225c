# augment: matting, compositing, recolouring, jitter, batch rendering.
# libdeflate for the fast PNG codec (png_writer.h); libdeflate-dev comes with
# libtiff-dev (a dependency of libopenimageio-dev).
find_path(LIBDEFLATE_INCLUDE_DIR libdeflate.h REQUIRED)
find_library(LIBDEFLATE_LIBRARY deflate REQUIRED)
egocap_stage_library(augment DEPS egocap_core egocap_storage ${OpenCV_LIBS} ${LIBDEFLATE_LIBRARY} Threads::Threads)
target_include_directories(egocap_augment PRIVATE ${LIBDEFLATE_INCLUDE_DIR})
# The per-pixel loops (keying, compositing, jitter, PNG filtering) are written
# as plain loops for the compiler to vectorise: -O3 (GCC's -O2 only vectorises
# with its "very cheap" cost model, which leaves most of them scalar). Not in
# Debug (the sanitizer build keeps its own flags). Same results either way: no
# fast-math, so no reassociation of floating-point sums. Only the pixel-loop
# files: GCC 12 at -O3 warns falsely (-Wrestrict) inside std::string in others.
set_source_files_properties(filters.cpp jitter.cpp matte.cpp recolour.cpp render.cpp PROPERTIES COMPILE_OPTIONS
                            "$<$<AND:$<CXX_COMPILER_ID:GNU,Clang>,$<NOT:$<CONFIG:Debug>>>:-O3>")
