# augment: matting, compositing, recolouring, jitter, batch rendering.
egocap_stage_library(augment DEPS egocap_core egocap_storage ${OpenCV_LIBS} Threads::Threads)
# The per-pixel loops (keying, compositing, jitter, PNG filtering) are written
# as plain loops for the compiler to vectorise: -O3 (GCC's -O2 only vectorises
# with its "very cheap" cost model, which leaves most of them scalar). Not in
# Debug (the sanitizer build keeps its own flags). Same results either way: no
# fast-math, so no reassociation of floating-point sums. Only the pixel-loop
# files: GCC 12 at -O3 warns falsely (-Wrestrict) inside std::string in others.
set_source_files_properties(filters.cpp jitter.cpp matte.cpp recolour.cpp render.cpp PROPERTIES COMPILE_OPTIONS
                            "$<$<AND:$<CXX_COMPILER_ID:GNU,Clang>,$<NOT:$<CONFIG:Debug>>>:-O3>")
