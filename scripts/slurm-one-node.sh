#!/usr/bin/env bash
# A private one-node Slurm cluster in a folder of its own: munged, slurmctld and slurmd
# with their own configuration, key, sockets, ports, state and logs, so that it touches
# nothing of a system Slurm or munge (tests/slurm.rs and `grsh bench cluster` use it).
#
#   bash scripts/slurm-one-node.sh start DIR   # starts the daemons; prints SLURM_CONF=...
#   SLURM_CONF=DIR/slurm.conf sbatch ...       # any Slurm command, against this cluster
#   bash scripts/slurm-one-node.sh stop DIR    # stops the daemons it started, by their pids
#
# Needs the Debian packages slurm-wlm and munge (scripts/setup.sh installs them) and root
# (slurmd runs jobs as their users). The node is this machine under its short host name,
# with every CPU it has; jobs are tracked by process (proctrack/linuxproc, task/none:
# no cgroups needed), CPUs are the consumable (select/cons_tres, CR_CPU).
set -euo pipefail

cmd="${1:-}"
dir="${2:-}"
if [ -z "$cmd" ] || [ -z "$dir" ]; then
  echo "usage: $0 start|stop DIR" >&2
  exit 2
fi
log() { printf 'slurm-one-node: %s\n' "$*" >&2; }

stop() {
  # The daemons this script started, newest first, each by the pid it recorded.
  for name in slurmd slurmctld munged; do
    pidfile="$dir/$name.pid"
    [ -f "$pidfile" ] || continue
    pid="$(cat "$pidfile" 2>/dev/null || true)"
    if [ -n "$pid" ] && kill -0 "$pid" 2>/dev/null; then
      kill "$pid" 2>/dev/null || true
      for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
      kill -9 "$pid" 2>/dev/null || true
    fi
    rm -f "$pidfile"
  done
}

if [ "$cmd" = stop ]; then
  stop
  exit 0
fi
if [ "$cmd" != start ]; then
  echo "usage: $0 start|stop DIR" >&2
  exit 2
fi

for tool in munged slurmctld slurmd sbatch sinfo; do
  if ! command -v "$tool" >/dev/null 2>&1 && [ ! -x "/usr/sbin/$tool" ]; then
    log "$tool is not installed (Debian: apt-get install slurm-wlm munge; scripts/setup.sh does it)"
    exit 3
  fi
done
if [ "$(id -u)" -ne 0 ]; then
  log "a one-node Slurm needs root: slurmd starts every job as its user"
  exit 3
fi
export PATH="$PATH:/usr/sbin"

mkdir -p "$dir"/{state,spool,munge}
dir="$(cd "$dir" && pwd)"
chmod 700 "$dir/munge"
trap 'log "start failed; stopping what started"; stop; exit 1' ERR

# Three free TCP ports, from the kernel (bind to port 0).
read -r ctld_port slurmd_port _ < <(python3 -c '
import socket
socks = [socket.socket() for _ in range(3)]
for s in socks: s.bind(("127.0.0.1", 0))
print(" ".join(str(s.getsockname()[1]) for s in socks))')
host="$(hostname -s)"
cpus="$(nproc)"

head -c 1024 /dev/urandom >"$dir/munge/munge.key"
chmod 400 "$dir/munge/munge.key"
munged --force --key-file="$dir/munge/munge.key" --socket="$dir/munge/munge.socket" \
  --pid-file="$dir/munged.pid" --log-file="$dir/munged.log" --seed-file="$dir/munge/seed"

cat >"$dir/slurm.conf" <<EOF
# A private one-node cluster made by scripts/slurm-one-node.sh.
ClusterName=grsh-test
SlurmctldHost=$host(127.0.0.1)
SlurmctldPort=$ctld_port
SlurmdPort=$slurmd_port
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$dir/munge/munge.socket
CredType=cred/munge
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/slurmctld.log
SlurmdLogFile=$dir/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SchedulerType=sched/backfill
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
MpiDefault=none
ReturnToService=2
SlurmctldTimeout=30
SlurmdTimeout=30
InactiveLimit=0
MinJobAge=300
KillWait=5
Waittime=0
NodeName=$host NodeAddr=127.0.0.1 CPUs=$cpus State=UNKNOWN
PartitionName=debug Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF

export SLURM_CONF="$dir/slurm.conf"
slurmctld -f "$SLURM_CONF"
slurmd -f "$SLURM_CONF" -N "$host"

# Ready when the node is idle.
for _ in $(seq 100); do
  state="$(sinfo -h -o %T 2>/dev/null | head -n1 || true)"
  if [ "$state" = idle ]; then
    log "one-node cluster up: node $host ($cpus CPUs), slurmctld on port $ctld_port"
    echo "SLURM_CONF=$SLURM_CONF"
    exit 0
  fi
  sleep 0.2
done
log "the node did not become idle (state '${state:-none}'); logs: $dir/slurmctld.log, $dir/slurmd.log"
tail -n 5 "$dir/slurmctld.log" "$dir/slurmd.log" >&2 || true
false
