# exports: dataset formats that need more than the store's SQLite — YOLO-pose
# folders, per-sequence HDF5 files (Debian's libhdf5, the C API) and
# WebDataset-style tar shards (libarchive). The COCO exporter and the record
# reader every exporter shares live in storage/ (core and SQLite only).
egocap_stage_library(exports DEPS egocap_core egocap_storage PkgConfig::HDF5 PkgConfig::LIBARCHIVE)
