# tracker: Gaussian body model, ray-casting renderer, energies, optimizer.
egocap_stage_library(tracker DEPS egocap_core)

# render.cpp and energy.cpp pass 8-float vectors (render_integrate.inc,
# energy_march.inc) between functions
# compiled for different ISAs inside one translation unit; GCC notes that the
# vector ABI changed in GCC 4.9 (-Wpsabi). Nothing crosses a library boundary,
# so the note is noise in every build log.
set_source_files_properties(render.cpp energy.cpp PROPERTIES COMPILE_OPTIONS
                            "$<$<CXX_COMPILER_ID:GNU>:-Wno-psabi>")
egocap_optimise_under_sanitizer(render.cpp energy.cpp)
