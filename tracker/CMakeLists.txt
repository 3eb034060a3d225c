# tracker: Gaussian body model, ray-casting renderer, energies, optimizer.
egocap_stage_library(tracker DEPS egocap_core)
