#include "storage/slurm_plan.h"

#include <algorithm>
#include <set>
#include <system_error>

#include <fmt/format.h>

#include "core/error.h"
#include "storage/atomic_file.h"

namespace egocap::storage {

namespace fs = std::filesystem;

namespace {

// The stages that shard, in the order a build runs them.
const std::vector<std::string> kShardedStages = {"track-rig", "annotate", "track-body", "augment"};

/// A path as one shell word.
std::string sh(const fs::path& p) {
  std::string out = "'";
  for (const char c : p.string()) out += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return out + "'";
}

void write_script(const fs::path& path, const std::string& text) {
  AtomicFile f(path);
  f.put(text);
  f.close();
  std::error_code ec;
  fs::permissions(path, fs::perms::owner_all | fs::perms::group_read | fs::perms::group_exec |
                            fs::perms::others_read | fs::perms::others_exec,
                  ec);
  if (ec) throw JobError(fmt::format("{}: cannot make it executable: {}", path.string(), ec.message()));
}

}  // namespace

void SlurmPlanOptions::validate() const {
  if (stages.empty()) throw_input_error("--stages", "expected one or more of track-rig, annotate, track-body, augment");
  std::set<std::string> seen;
  for (const auto& s : stages) {
    if (std::find(kShardedStages.begin(), kShardedStages.end(), s) == kShardedStages.end())
      throw_input_error("--stages", "unknown stage '{}': expected track-rig, annotate, track-body or augment", s);
    if (!seen.insert(s).second) throw_input_error("--stages", "stage '{}' is given twice", s);
  }
  for (const auto& [s, args] : stage_args)
    if (!seen.count(s)) throw_input_error("--args", "'{}' is not one of the planned stages", s);
  if (shards < 1) throw_input_error("--shards", "expected at least 1 shard, got {}", shards);
  if (chunk_frames < 1) throw_input_error("--chunk-frames", "expected at least 1 frame, got {}", chunk_frames);
  if (cpus_per_task < 1) throw_input_error("--cpus-per-task", "expected at least 1, got {}", cpus_per_task);
  if (db.empty()) throw_input_error("--db", "the store the first stage reads is required");
  if (!fs::is_regular_file(db)) throw_input_error(db.string(), "no such store (--db)");
  if (egocap.empty() || !fs::is_regular_file(egocap))
    throw_input_error("--egocap", "'{}' is not the egocap executable", egocap.string());
}

SlurmPlan write_slurm_plan(const SlurmPlanOptions& o) {
  o.validate();
  const fs::path out = fs::absolute(o.out).lexically_normal();
  const fs::path egocap = fs::absolute(o.egocap).lexically_normal();
  for (const char* d : {"", "shards", "logs"}) {
    std::error_code ec;
    fs::create_directories(out / d, ec);
    if (ec) throw JobError(fmt::format("{}: cannot create the plan's folder: {}", (out / d).string(), ec.message()));
  }
  std::string resources = fmt::format("#SBATCH --cpus-per-task={}\n", o.cpus_per_task);
  if (!o.partition.empty()) resources += fmt::format("#SBATCH --partition={}\n", o.partition);
  if (!o.time_limit.empty()) resources += fmt::format("#SBATCH --time={}\n", o.time_limit);
  if (!o.mem.empty()) resources += fmt::format("#SBATCH --mem={}\n", o.mem);

  SlurmPlan plan;
  plan.submit = out / "submit.sh";
  std::string submit = fmt::format(
      "#!/bin/bash\n"
      "# egocap slurm plan: submits the stages of this build that have not finished\n"
      "# (a shard's task leaves shards/<stage>-<I>.done, a merge <stage>.done), each\n"
      "# job after the one before it (afterok), and prints the last job's id. Run it\n"
      "# again after a failure or a cancelled task: only what is missing is submitted.\n"
      "set -euo pipefail\n"
      "N={}\n"
      "after=\"\"\n"
      "submit() {{\n"
      "  sbatch --parsable --kill-on-invalid-dep=yes ${{after:+--dependency=afterok:$after}} \"$@\" | cut -d';' -f1\n"
      "}}\n",
      o.shards);
  fs::path input = fs::absolute(o.db).lexically_normal();
  for (size_t k = 0; k < o.stages.size(); ++k) {
    const std::string& stage = o.stages[k];
    const std::string tag = fmt::format("{:02d}-{}", k + 1, stage);
    const std::string args = o.stage_args.count(stage) ? " " + o.stage_args.at(stage) : std::string();
    const fs::path merged = out / (stage + ".db");
    const fs::path tasks = out / (tag + ".sbatch"), merge = out / (tag + "-merge.sbatch");
    const std::string shard_db = (out / "shards" / stage).string() + "-$I.db";
    const std::string shard_done = (out / "shards" / stage).string() + "-$I.done";
    write_script(tasks, fmt::format("#!/bin/bash\n"
                                    "# egocap slurm plan: stage {} of {}, {}: one task per shard (a job array).\n"
                                    "#SBATCH --job-name=egocap-{}\n"
                                    "#SBATCH --array=1-{}\n"
                                    "#SBATCH --requeue\n"
                                    "#SBATCH --open-mode=append\n"
                                    "#SBATCH --output={}\n"
                                    "{}"
                                    "set -euo pipefail\n"
                                    "I=\"${{SLURM_ARRAY_TASK_ID:?submit this script with sbatch, as a job array}}\"\n"
                                    "{} {} --db {} --shard \"$I/{}\" --shard-db \"{}\" --chunk-frames {}{}\n"
                                    "touch \"{}\"\n",
                                    k + 1, o.stages.size(), stage, tag, o.shards,
                                    (out / "logs" / (tag + "-%a.log")).string(), resources, sh(egocap), stage,
                                    sh(input), o.shards, shard_db, o.chunk_frames, args, shard_done));
    std::string shards;
    for (int i = 1; i <= o.shards; ++i) shards += " " + sh((out / "shards" / fmt::format("{}-{}.db", stage, i)));
    write_script(merge, fmt::format("#!/bin/bash\n"
                                    "# egocap slurm plan: stage {} of {}, {}: merges the shards, then runs the stage\n"
                                    "# once more on the merged store to finish its jobs.\n"
                                    "#SBATCH --job-name=egocap-{}-merge\n"
                                    "#SBATCH --requeue\n"
                                    "#SBATCH --open-mode=append\n"
                                    "#SBATCH --output={}\n"
                                    "{}"
                                    "set -euo pipefail\n"
                                    "{} db merge --out {}{}\n"
                                    "{} {} --db {} --chunk-frames {}{}\n"
                                    "touch {}\n",
                                    k + 1, o.stages.size(), stage, tag, (out / "logs" / (tag + "-merge.log")).string(),
                                    resources, sh(egocap), sh(merged), shards, sh(egocap), stage, sh(merged),
                                    o.chunk_frames, args, sh(out / (stage + ".done"))));
    submit += fmt::format(
        "# stage {}: {}\n"
        "if [ ! -e {} ]; then\n"
        "  missing=\"\"\n"
        "  for i in $(seq 1 \"$N\"); do\n"
        "    [ -e \"{}-$i.done\" ] || missing=\"$missing${{missing:+,}}$i\"\n"
        "  done\n"
        "  if [ -n \"$missing\" ]; then after=$(submit --array=\"$missing\" {}); fi\n"
        "  after=$(submit {})\n"
        "fi\n",
        k + 1, stage, sh(out / (stage + ".done")), (out / "shards" / stage).string(), sh(tasks), sh(merge));
    plan.scripts.push_back(tasks);
    plan.scripts.push_back(merge);
    input = merged;
  }
  submit +=
      "if [ -z \"$after\" ]; then echo \"every stage of this plan is done\" >&2; exit 0; fi\n"
      "echo \"$after\"\n";
  write_script(plan.submit, submit);
  plan.final_db = input;
  return plan;
}

}  // namespace egocap::storage
