#!/usr/bin/env bash
# navfi on a real Slurm: a one-node cluster on this machine (munge, slurmctld, slurmd from
# Debian's slurm-wlm), a campaign submitted as 4 shards with `navfi slurm --submit`, the
# merged store compared with a single `navfi run` of the same campaign; then a shard's task
# cancelled mid-run (scancel), the campaign submitted again (only that shard runs), and the
# merged store compared again. Every daemon it starts is stopped by its pid at exit.
#
# Usage: tests/slurm.sh [NAVFI]   (as root; default NAVFI: target/debug/navfi, built here)
# Called from .ci/run. Needs about a minute and a half on 2 cores once Slurm is installed.
set -euo pipefail
cd "$(dirname "$0")/.."

if [ "$(id -u)" != 0 ]; then
  echo "tests/slurm.sh: run as root (it starts slurmctld and slurmd)" >&2
  exit 2
fi
if ! command -v sbatch >/dev/null || ! command -v munged >/dev/null; then
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq slurm-wlm munge >/dev/null
fi

if [ $# -ge 1 ]; then
  navfi=$(realpath "$1")
else
  cargo build --locked -q -p navfi
  navfi=$(realpath target/debug/navfi)
fi

work=$(mktemp -d /tmp/navfi-slurm.XXXXXX)
stop() {
  # Job steps report to slurmd as they end: let them, then stop the daemons.
  for _ in $(seq 20); do
    pgrep -x slurmstepd >/dev/null || break
    sleep 0.5
  done
  for pid_file in "$work/slurmd.pid" "$work/slurmctld.pid" "$work/munge/munged.pid"; do
    if [ -s "$pid_file" ]; then
      kill "$(cat "$pid_file")" 2>/dev/null || true
    fi
  done
  sleep 1
  rm -rf "$work"
}
trap stop EXIT

# --- a one-node cluster --------------------------------------------------------------
mkdir -p "$work/state" "$work/spool" "$work/munge"
chmod 700 "$work/munge"
head -c 1024 /dev/urandom >"$work/munge/munge.key"
chmod 600 "$work/munge/munge.key"
munged --force --socket="$work/munge/munge.sock" --key-file="$work/munge/munge.key" \
  --pid-file="$work/munge/munged.pid" --log-file="$work/munge/munged.log" \
  --seed-file="$work/munge/munged.seed"
node=$(hostname -s)
cat >"$work/slurm.conf" <<EOF
ClusterName=navfitest
SlurmctldHost=$node(127.0.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$work/munge/munge.sock
CredType=cred/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
MpiDefault=none
StateSaveLocation=$work/state
SlurmdSpoolDir=$work/spool
SlurmctldPidFile=$work/slurmctld.pid
SlurmdPidFile=$work/slurmd.pid
SlurmctldLogFile=$work/slurmctld.log
SlurmdLogFile=$work/slurmd.log
SlurmctldPort=16817
SlurmdPort=16818
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
JobCompType=jobcomp/none
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
NodeName=$node NodeAddr=127.0.0.1 CPUs=$(nproc) RealMemory=1000 State=UNKNOWN
PartitionName=test Nodes=ALL Default=YES MaxTime=INFINITE State=UP
EOF
export SLURM_CONF="$work/slurm.conf"
slurmctld -i
slurmd
for _ in $(seq 60); do
  if sinfo -h -o %t 2>/dev/null | grep -q idle; then break; fi
  sleep 0.5
done
sinfo -h -o %t | grep -q idle || { echo "the node did not come up" >&2; cat "$work"/*.log >&2; exit 1; }

# --- a campaign: 5 points x 2400 repetitions, a few seconds a shard -------------------
cat >"$work/campaign.toml" <<'EOF'
[campaign]
name = "slurm-test"
seed = 11
repetitions = 2400

[system]
env = "gridworld"
map = "low"
episodes = 1000

[[sweep]]
model = "flip"
ber = [0.01, 0.05]
episode = [100, 900]

[[sweep]]
model = "none"
EOF

# The store's trials as sorted CSV without the wall times (column 13, duration_us).
trials() {
  "$navfi" export "$1" --csv -o "$work/export.csv"
  cut -d, -f13 --complement "$work/export.csv" | sort
}

job_name() { sed -n 's/.*"job_name": "\(.*\)".*/\1/p' "$1/navfi-slurm.json"; }

# Waits until no job of the folder is in the queue (shards and merge), up to 5 minutes.
wait_for_queue() {
  local name
  name=$(job_name "$1")
  for _ in $(seq 600); do
    if [ -z "$(squeue -h -n "$name,$name-merge" -o %i)" ]; then return 0; fi
    sleep 0.5
  done
  echo "jobs of $1 still queued after 5 minutes" >&2
  squeue >&2
  exit 1
}

start=$(date +%s)
"$navfi" run "$work/campaign.toml" --store "$work/single.sqlite" 2>/dev/null
trials "$work/single.sqlite" >"$work/single.txt"
echo "single run: $(wc -l <"$work/single.txt") trials"

# 1. Four shards and the merge after them.
"$navfi" slurm "$work/campaign.toml" --shards 4 --dir "$work/one" --submit
wait_for_queue "$work/one"
"$navfi" status "$work/one"
trials "$work/one/merged.sqlite" >"$work/one.txt"
cmp "$work/single.txt" "$work/one.txt"
echo "ok: the merged store of 4 shards equals the single run"

# 2. A shard cancelled mid-run: the merge is cancelled with it; submitting again runs that
#    shard alone (from where its store stopped), then the merge.
"$navfi" slurm "$work/campaign.toml" --shards 4 --dir "$work/two" --submit
victim=""
for _ in $(seq 600); do
  victim=$("$navfi" status "$work/two" | sed -n 's/^  shard \([0-9]*\): partial, .* job \([0-9_]*\) RUNNING$/\1 \2/p' | head -1)
  if [ -n "$victim" ]; then break; fi
  sleep 0.1
done
[ -n "$victim" ] || { echo "no shard was caught mid-run" >&2; exit 1; }
read -r shard job <<<"$victim"
scancel "$job"
echo "cancelled shard $shard (job $job) mid-run"
wait_for_queue "$work/two"
"$navfi" status "$work/two" | tee "$work/status.txt"
grep -q "^  shard $shard: partial" "$work/status.txt"
grep -q "^merged: not yet" "$work/status.txt"
"$navfi" slurm "$work/campaign.toml" --shards 4 --dir "$work/two" --submit | tee "$work/again.txt"
grep -q "^submitted shards $shard: job" "$work/again.txt"
wait_for_queue "$work/two"
trials "$work/two/merged.sqlite" >"$work/two.txt"
cmp "$work/single.txt" "$work/two.txt"
echo "ok: after a cancelled shard and a second submission, the merged store equals the single run"
echo "tests/slurm.sh: passed in $(($(date +%s) - start)) s"
