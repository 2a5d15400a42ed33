#!/usr/bin/env bash
# A real Slurm test of `eamarl sweep --emit slurm`: installs Debian's slurm-wlm and munge (if
# missing), starts a one-node cluster on localhost (munged, slurmctld, slurmd, all with their
# config, key, state and logs in a throwaway folder: nothing under /etc is touched), submits the
# emitted job array of configs/experiments/smoke.toml, waits for it, and checks that every run
# finished; then submits it again and checks that every task was a skip. Needs root (munged and
# slurmd run as root here) and apt for the install. Exit 0: passed; 1: the sweep failed on a
# working cluster; 77: no cluster could be set up here (the reason is printed), nothing tested.
#   scripts/slurm-test.sh            # uses target/release/eamarl, building it if missing
#   EAMARL=path/to/eamarl scripts/slurm-test.sh
# Other experiment files, at a shortened budget (one array each, all checked the same way):
#   scripts/slurm-test.sh configs/experiments/table{1,2,3,4}.toml -- --episodes 40 --seeds 2
set -euo pipefail
cd "$(dirname "$0")/.."
skip() {
    echo "SKIP: $*"
    exit 77
}
experiments=()
while [ $# -gt 0 ] && [ "$1" != "--" ]; do
    experiments+=("$1")
    shift
done
[ "${1:-}" = "--" ] && shift
budget=("$@") # flags for every sweep command (--episodes N --seeds S)
[ ${#experiments[@]} -gt 0 ] || experiments=(configs/experiments/smoke.toml)
bin="${EAMARL:-target/release/eamarl}"
[ -x "$bin" ] || cargo build --release
bin="$(realpath "$bin")"
if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null; then
    echo "installing slurm-wlm and munge"
    export DEBIAN_FRONTEND=noninteractive
    apt-get install -y -qq slurm-wlm munge >/dev/null 2>&1 ||
        { apt-get update -qq && apt-get install -y -qq slurm-wlm munge >/dev/null; } ||
        skip "cannot install slurm-wlm and munge with apt-get"
fi
work="$(mktemp -d /tmp/eamarl-slurm.XXXXXX)"
pids=()
cleanup() {
    for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
    pkill -f "slurmstepd.*$work" 2>/dev/null || true
}
trap cleanup EXIT
mkdir -p "$work"/{state,spool,munge,runs}
chmod 700 "$work/munge"
dd if=/dev/urandom of="$work/munge/munge.key" bs=1024 count=1 status=none
chmod 400 "$work/munge/munge.key"
sock="$work/munge/munge.socket"
munged --force --key-file="$work/munge/munge.key" --socket="$sock" \
    --pid-file="$work/munge/munged.pid" --log-file="$work/munge/munged.log" \
    --seed-file="$work/munge/munged.seed" || skip "munged does not start: $(tail -3 "$work/munge/munged.log")"
pids+=("$(cat "$work/munge/munged.pid")")

host="$(hostname -s)"
cpus="$(nproc)"
mem="$(awk '/MemTotal/ {print int($2 / 1024 * 0.8)}' /proc/meminfo)"
export SLURM_CONF="$work/slurm.conf"
cat >"$SLURM_CONF" <<EOF
ClusterName=eamarl-test
SlurmctldHost=$host
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$sock
CredType=cred/munge
StateSaveLocation=$work/state
SlurmdSpoolDir=$work/spool
SlurmctldPidFile=$work/slurmctld.pid
SlurmdPidFile=$work/slurmd.pid
SlurmctldLogFile=$work/slurmctld.log
SlurmdLogFile=$work/slurmd.log
SlurmctldPort=16817
SlurmdPort=16818
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
SchedulerType=sched/backfill
MpiDefault=none
ReturnToService=2
NodeName=$host CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=test Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
slurmctld -i || skip "slurmctld does not start: $(tail -5 "$work/slurmctld.log")"
slurmd || skip "slurmd does not start: $(tail -5 "$work/slurmd.log")"
sleep 1
pids+=("$(cat "$work/slurmctld.pid")" "$(cat "$work/slurmd.pid")")
for _ in $(seq 60); do
    sinfo -h -o %T 2>/dev/null | grep -qE '^idle' && break
    sleep 1
done
sinfo
sinfo -h -o %T | grep -qE '^idle' ||
    skip "the node never became idle: $(tail -5 "$work/slurmctld.log" "$work/slurmd.log")"

fail=0
total=0
for exp in "${experiments[@]}"; do
    name="$(basename "$exp" .toml)"
    runs="$work/runs/$name"
    sweep() { "$bin" sweep "$exp" --runs "$runs" "${budget[@]}" "$@"; }
    sweep --emit slurm --out "$work/$name.sh" --time 00:10:00 --mem 500M
    n="$(grep -c . <(sweep --list))"
    total=$((total + n))
    echo "$name: submitting $n array tasks"
    sbatch --wait "$work/$name.sh" || echo "sbatch reports a failed task"
    for d in $(sweep --list | awk '{print $2}'); do
        if grep -q '"status": "finished"' "$d/summary.json" 2>/dev/null; then
            echo "ok       $(basename "$d")"
        else
            echo "FAIL     $(basename "$d") did not finish"
            fail=1
        fi
    done
    echo "$name: resubmitting, every task must be a skip"
    sbatch --wait "$work/$name.sh" || fail=1
    skips="$(cat "$runs/.sweep-logs"/slurm-*.out | grep -c 'skipped' || true)"
    echo "$skips of $n tasks skipped on resubmission"
    [ "$skips" -eq "$n" ] || fail=1
    "$bin" report --sweep "$exp" --runs-dir "$runs" "${budget[@]}"
done
if [ "$fail" -ne 0 ]; then
    echo "FAIL: see $work"
    exit 1
fi
n=$total
echo "PASS: $n runs of a Slurm job array on $host, each finished; a resubmission skipped all"
rm -rf "$work"
