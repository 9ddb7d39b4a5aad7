#!/usr/bin/env bash
# The Slurm launcher on a real Slurm: starts a one-node cluster on this machine (Debian's slurm-wlm and munge,
# everything on loopback), runs the smoke experiment through it with one task cancelled mid-run, checks that
# the run is named as cancelled, that the same command resubmits only that run (which resumes from its
# checkpoint) and that the report then equals the local launcher's; checks the one-line errors for a rejected
# partition and for no sbatch on the PATH; and stops what it started.
#
#   scripts/slurm_local.sh [LOCAL_SMOKE_DIR]
#
# LOCAL_SMOKE_DIR: a smoke experiment made by the local launcher with the same revision (CI passes the one
# `cargo xtask ci` just wrote); without it, one is made first. Needs root and apt-get (or slurm-wlm and munge
# installed); otherwise it says so and exits 0 without testing.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD

say() { echo "slurm-local: $*"; }
fail() { echo "slurm-local: FAILED: $*" >&2; exit 1; }

if ! command -v slurmctld >/dev/null 2>&1 || ! command -v munged >/dev/null 2>&1; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    say "installing slurm-wlm and munge"
    (timeout 600 apt-get install -y -qq slurm-wlm munge >/dev/null 2>&1 ||
      (timeout 300 apt-get update -qq >/dev/null 2>&1 && timeout 600 apt-get install -y -qq slurm-wlm munge >/dev/null 2>&1)) ||
      { say "SKIPPED: slurm-wlm and munge could not be installed"; exit 0; }
  else
    say "SKIPPED: no Slurm here, and installing it needs root and apt-get"
    exit 0
  fi
fi

WORK=$(mktemp -d "$ROOT/target/slurm-local.XXXXXX")
export SLURM_CONF=$WORK/slurm.conf
MUNGE_PID=
cleanup() {
  set +e
  # Every job of this cluster first, so that no task outlives it.
  if [ -f "$WORK/slurmctld.pid" ]; then
    scancel --quiet --user "$(id -un)" 2>/dev/null
    for _ in $(seq 30); do [ -z "$(squeue -h 2>/dev/null)" ] && break; sleep 1; done
  fi
  [ -f "$WORK/slurmd.pid" ] && kill "$(cat "$WORK/slurmd.pid")" 2>/dev/null
  [ -f "$WORK/slurmctld.pid" ] && kill "$(cat "$WORK/slurmctld.pid")" 2>/dev/null
  [ -n "$MUNGE_PID" ] && kill "$MUNGE_PID" 2>/dev/null
  sleep 1
  say "stopped the cluster"
}
trap cleanup EXIT

# munge: a key of this cluster's own, its socket in the work folder.
mkdir -p "$WORK/munge" "$WORK/state" "$WORK/spool"
chmod 700 "$WORK/munge"
dd if=/dev/urandom of="$WORK/munge/munge.key" bs=1024 count=1 status=none
chmod 400 "$WORK/munge/munge.key"
SOCKET=$WORK/munge/munge.socket
munged --force --key-file="$WORK/munge/munge.key" --socket="$SOCKET" --pid-file="$WORK/munge/munged.pid" \
  --log-file="$WORK/munge/munged.log" --seed-file="$WORK/munge/munged.seed"
MUNGE_PID=$(cat "$WORK/munge/munged.pid")

CPUS=$(nproc)
MEM=$(( $(awk '/MemTotal/ {print $2}' /proc/meminfo) / 1024 - 1024 ))
cat > "$SLURM_CONF" <<EOF
ClusterName=mosyn-local
SlurmctldHost=localhost(127.0.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$SOCKET
CredType=cred/munge
StateSaveLocation=$WORK/state
SlurmdSpoolDir=$WORK/spool
SlurmctldPidFile=$WORK/slurmctld.pid
SlurmdPidFile=$WORK/slurmd.pid
SlurmctldLogFile=$WORK/slurmctld.log
SlurmdLogFile=$WORK/slurmd.log
SlurmctldPort=16817
SlurmdPort=16818
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU_Memory
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
MpiDefault=none
ReturnToService=2
SchedulerType=sched/backfill
NodeName=localhost NodeAddr=127.0.0.1 CPUs=$CPUS RealMemory=$MEM State=UNKNOWN
PartitionName=debug Nodes=localhost Default=YES MaxTime=INFINITE State=UP
EOF
slurmctld -f "$SLURM_CONF"
slurmd -f "$SLURM_CONF"
for _ in $(seq 60); do
  sinfo -h -o '%t' 2>/dev/null | grep -qE '^(idle|mix|alloc)' && break
  sleep 1
done
sinfo -h -o '%t' | grep -qE '^(idle|mix|alloc)' || { cat "$WORK/slurmctld.log" "$WORK/slurmd.log" >&2; fail "the node did not come up"; }
say "cluster up: $(sinfo -h -o '%P %D node(s) %c CPUs %t')"

XTASK=(cargo xtask experiment --preset smoke)
LOCAL=${1:-}
if [ -z "$LOCAL" ]; then
  LOCAL=$WORK/local
  say "the local launcher's smoke experiment, for comparison"
  "${XTASK[@]}" --out "$LOCAL"
fi
[ -f "$LOCAL/results.json" ] || fail "$LOCAL/results.json: no local smoke experiment there"

export MOSYN_SLURM_POLL_SECONDS=1
OUT=$WORK/slurm
SLURM_ARGS=(--launcher slurm --cpus-per-task 1 --mem 2G --time 30 --out "$OUT")

# The errors: a partition Slurm rejects, and no sbatch on the PATH.
if err=$("${XTASK[@]}" "${SLURM_ARGS[@]}" --partition no-such-partition 2>&1); then fail "a bad partition was accepted"; fi
echo "$err" | grep -q "sbatch refused the job: .*[Pp]artition" || fail "no clear line for a bad partition: $err"
say "a bad partition: $(echo "$err" | tail -1)"
if err=$(PATH="$(dirname "$(command -v cargo)")" "${XTASK[@]}" "${SLURM_ARGS[@]}" 2>&1); then fail "ran without sbatch"; fi
echo "$err" | grep -q "no sbatch on the PATH" || fail "no clear line without sbatch: $err"
say "no sbatch: $(echo "$err" | tail -1)"
rm -rf "$OUT"

# The grid, one task cancelled once its run has trained (a checkpoint is there) and is scoring.
"${XTASK[@]}" "${SLURM_ARGS[@]}" --no-wait
JOB=$(head -1 "$OUT/slurm.job")
VICTIM=latent-ode-k3-s1
INDEX=$(grep -o 'RUNS=(.*)' "$OUT/experiment.sbatch" | tr -d '()' | cut -d= -f2 | tr ' ' '\n' | grep -nx "$VICTIM" | cut -d: -f1)
INDEX=$((INDEX - 1))
for _ in $(seq 600); do
  [ -f "$OUT/runs/$VICTIM/checkpoint/state.json" ] && break
  sleep 0.5
done
[ -f "$OUT/runs/$VICTIM/checkpoint/state.json" ] || fail "$VICTIM never wrote a checkpoint"
scancel "${JOB}_${INDEX}"
say "cancelled task ${JOB}_${INDEX} ($VICTIM) after its checkpoint"
while [ -n "$(squeue -h -j "$JOB" 2>/dev/null)" ]; do sleep 1; done
if err=$(cargo xtask experiment --report "$OUT" 2>&1); then fail "the report did not name the cancelled task"; fi
echo "$err" | grep -q "FAILED $VICTIM (${JOB}_${INDEX} on .*) CANCELLED: see " || fail "the cancelled task was not named: $err"
say "named: $(echo "$err" | grep "FAILED $VICTIM")"

# The same command again: only the cancelled run goes back, and its training resumes.
log=$("${XTASK[@]}" "${SLURM_ARGS[@]}" 2>&1) || { echo "$log" >&2; fail "the resubmission did not complete the grid"; }
echo "$log" | grep -q "submitted job .* (1 of 6 runs" || fail "the resubmission was not of the one run: $log"
grep -q "resum" "$OUT/runs/$VICTIM.logs/train.log" || fail "$VICTIM did not resume from its checkpoint"
say "resubmitted: $(echo "$log" | grep 'submitted job')"
echo "$log" | grep "slurm job" | sed 's/^ */slurm-local:   /'

# The record and the numbers.
python3 - "$LOCAL" "$OUT" <<'EOF'
import json, sys
local, slurm = (json.load(open(f"{d}/results.json")) for d in sys.argv[1:3])
exp = json.load(open(f"{sys.argv[2]}/experiment.json"))
assert exp["launcher"] == "slurm" and exp["slurm"]["job_id"], exp.get("slurm")
tasks = exp["slurm"]["tasks"]
assert len(tasks) == 6 and all(t["state"] == "COMPLETED" and t["node"] and t["seconds"] > 0 for t in tasks), tasks
# Every number but the training time, which is the machine's.
rows = lambda r: [{k: v for k, v in row.items() if k != "train_seconds"} for row in r["rows"]]
assert rows(local) == rows(slurm), "the Slurm grid's results differ from the local launcher's"
# report.md up to its "Runs" section (each command's seconds), but for the line with the wall time.
def strip(d):
    text = open(f"{d}/report.md").read().split("\n## Runs\n")[0]
    return [l for l in text.split("\n") if "wall time" not in l]
assert strip(sys.argv[1]) == strip(sys.argv[2]), "report.md differs beyond its wall-time line and run times"
print(f"slurm-local: results.json rows and report.md equal the local launcher's; job {exp['slurm']['job_id']}, "
      f"tasks on {sorted({t['node'] for t in tasks})}, {sum(t['seconds'] for t in tasks):.0f} s of task time")
EOF
say "ok"
KEEP=${MOSYN_SLURM_KEEP:-}
[ -n "$KEEP" ] || trap 'cleanup; rm -rf "$WORK"' EXIT
