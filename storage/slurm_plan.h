#pragma once
// `egocap slurm plan`: the sbatch scripts of a dataset build split in shards
// (storage/shard.h), for a user to submit — the workbench schedules nothing
// itself.
//
// For each stage, in the order given (each reads the store the one before it
// merged): `NN-<stage>.sbatch`, a job array of one task per shard running
// `egocap <stage> --db <input> --shard $SLURM_ARRAY_TASK_ID/N --shard-db
// shards/<stage>-<I>.db --chunk-frames K <the stage's options>`, requeueable
// (a task requeued after a node failure or pre-emption resumes its shard
// store); and `NN-<stage>-merge.sbatch`, which merges the shards into
// `<stage>.db` and runs the stage once more on it to finish its jobs. A task
// that succeeded leaves `shards/<stage>-<I>.done`, a merge `<stage>.done`.
//
// `submit.sh` submits what is not done yet, each job with
// --dependency=afterok on the one before (--kill-on-invalid-dep=yes, so a
// failure cancels what waits on it), and prints the last job's id. Run it
// again after a failure: only the missing shards, the merges after them and
// the later stages are submitted. The stores are files on a filesystem every
// node sees (as Slurm clusters share /home or a scratch filesystem).

#include <filesystem>
#include <map>
#include <string>
#include <vector>

namespace egocap::storage {

struct SlurmPlanOptions {
  std::filesystem::path db;                   ///< the store the first stage reads
  std::vector<std::string> stages;            ///< in order; of track-rig, annotate, track-body, augment
  int shards = 1;
  int64_t chunk_frames = 100;                 ///< --chunk-frames of every stage
  std::filesystem::path out;                  ///< the plan's folder (scripts, shards, logs, merged stores)
  std::filesystem::path egocap;               ///< the egocap executable the nodes run
  std::map<std::string, std::string> stage_args;  ///< stage -> its options, shell words as given
  std::string partition;                      ///< --partition; empty: the cluster's default
  std::string time_limit;                     ///< --time; empty: the partition's default
  int cpus_per_task = 2;
  std::string mem;                            ///< --mem; empty: the cluster's default

  /// InputError naming the option for an unknown or repeated stage, shards < 1,
  /// a stage_args key that is not a planned stage, cpus < 1.
  void validate() const;
};

struct SlurmPlan {
  std::filesystem::path submit;               ///< submit.sh
  std::vector<std::filesystem::path> scripts; ///< the sbatch files, in submission order
  std::filesystem::path final_db;             ///< the last stage's merged store
};

/// Writes the plan's files under options.out (created; existing scripts are
/// replaced, shard stores and logs are kept: a replanned build resumes).
SlurmPlan write_slurm_plan(const SlurmPlanOptions& options);

}  // namespace egocap::storage
