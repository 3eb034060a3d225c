#!/bin/bash
# A one-node Slurm cluster on this machine, from Debian's slurm-wlm and munge,
# for the cluster tier's tests (tests/*/*_cluster_test.cpp) and for trying a
# plan by hand. Everything lives in STATE_DIR: the munge key and socket, the
# slurm.conf, the controller's state, the logs and the daemons' pid files;
# nothing under /etc is touched. Needs root (slurmd runs jobs as their user).
#
#   scripts/slurm_one_node.sh start STATE_DIR   prints "export SLURM_CONF=..." on success
#   scripts/slurm_one_node.sh stop STATE_DIR    stops the daemons it started (by their pid files)
#
# The ports are picked at random in 20000-29999 so that two test runs do not
# meet. The node has this machine's CPU count and is the default partition "test".
set -euo pipefail
cmd=${1:?usage: slurm_one_node.sh start|stop STATE_DIR}
dir=${2:?usage: slurm_one_node.sh start|stop STATE_DIR}
mkdir -p "$dir"
dir=$(cd "$dir" && pwd)

stop_pid_file() {
  local f=$1
  [ -s "$f" ] || return 0
  local pid
  pid=$(cat "$f")
  if kill -0 "$pid" 2>/dev/null; then
    kill "$pid" 2>/dev/null || true
    for _ in $(seq 1 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
    kill -9 "$pid" 2>/dev/null || true
  fi
  rm -f "$f"
}

if [ "$cmd" = stop ]; then
  stop_pid_file "$dir/slurmd.pid"
  stop_pid_file "$dir/slurmctld.pid"
  stop_pid_file "$dir/munged.pid"
  exit 0
fi
[ "$cmd" = start ] || { echo "slurm_one_node.sh: unknown command '$cmd' (start|stop)" >&2; exit 2; }

for exe in munged mungekey slurmctld slurmd sbatch sinfo; do
  command -v "$exe" >/dev/null || { echo "slurm_one_node.sh: $exe not found (apt-get install slurm-wlm munge)" >&2; exit 2; }
done
[ "$(id -u)" = 0 ] || { echo "slurm_one_node.sh: needs root (slurmd)" >&2; exit 2; }

node=$(hostname -s)
cpus=$(nproc)
mem_mb=$(( $(awk '/MemTotal/ {print $2}' /proc/meminfo) / 1024 / 2 ))
ctl_port=$(( 20000 + RANDOM % 5000 * 2 ))
d_port=$(( ctl_port + 1 ))
mkdir -p "$dir/munge" "$dir/state" "$dir/spool" "$dir/log"
chmod 700 "$dir/munge"
[ -s "$dir/munge/munge.key" ] || mungekey --create --keyfile="$dir/munge/munge.key" --force
chmod 400 "$dir/munge/munge.key"
munged --force --socket="$dir/munge/munge.socket" --key-file="$dir/munge/munge.key" \
  --pid-file="$dir/munged.pid" --log-file="$dir/log/munged.log" --seed-file="$dir/munge/munge.seed"

cat > "$dir/slurm.conf" <<CONF
# A one-node cluster for egocap's tests (scripts/slurm_one_node.sh).
ClusterName=egocaptest
SlurmctldHost=$node(127.0.0.1)
SlurmctldPort=$ctl_port
SlurmdPort=$d_port
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$dir/munge/munge.socket
CredType=cred/munge
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/log/slurmctld.log
SlurmdLogFile=$dir/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
MpiDefault=none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
ReturnToService=2
SlurmdParameters=config_overrides
MinJobAge=600
NodeName=$node NodeAddr=127.0.0.1 CPUs=$cpus RealMemory=$mem_mb State=UNKNOWN
PartitionName=test Nodes=$node Default=YES MaxTime=INFINITE State=UP
CONF
export SLURM_CONF="$dir/slurm.conf"
slurmctld -f "$SLURM_CONF" -i
slurmd -f "$SLURM_CONF" -N "$node"
# Ready when the node is idle.
for _ in $(seq 1 100); do
  state=$(sinfo -h -n "$node" -o %t 2>/dev/null || true)
  if [ "$state" = idle ]; then
    echo "export SLURM_CONF=$SLURM_CONF"
    exit 0
  fi
  sleep 0.2
done
echo "slurm_one_node.sh: the node did not come up (state '${state:-none}'); logs in $dir/log" >&2
tail -n 20 "$dir/log/slurmctld.log" "$dir/log/slurmd.log" >&2 || true
exit 1
