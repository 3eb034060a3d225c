# storage: the SQLite label store (migrations in schemas/sql) and exporters.
egocap_stage_library(storage DEPS egocap_core SQLite::SQLite3)
