#!/bin/bash
# `ballast study --slurm` on a real one-node Slurm cluster started on this machine (issue 12).
#
#   tests/slurm/run.sh [BALLAST]      (or BALLAST=... tests/slurm/run.sh; run by `cargo xtask slurm-check`)
#
# Installs Debian's slurm-wlm and munge where missing (apt-get, as root), starts a private
# munged, slurmctld and slurmd (their own socket, ports, state and spool under a temp dir, so
# that nothing of an installed Slurm is used or changed), submits a 4-run study with
# `ballast study STUDY --slurm`, waits for its array tasks (bounded), gathers it with
# `ballast study collect`, runs the same study here with `--jobs $(nproc)`, and compares the two
# study.csv files. Stops the daemons it started, by their pids, and removes its temp dir on
# exit, also on failure. Prints the total time and PASS or FAIL; exits non-zero on failure.
set -euo pipefail

started=$SECONDS
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(cd "$here/../.." && pwd)"
ballast="${1:-${BALLAST:-$repo/target/release/ballast}}"
# Bounds of the waits, s.
node_timeout=60
study_timeout=300

work=""
pids=()
verdict="FAIL"

say() { echo "slurm-check: $*"; }

cleanup() {
    local code=$?
    # The daemons this script started, newest first, by their pids.
    for ((i = ${#pids[@]} - 1; i >= 0; i--)); do
        kill -TERM "${pids[i]}" 2>/dev/null || true
    done
    for pid in "${pids[@]}"; do
        for _ in $(seq 50); do
            kill -0 "$pid" 2>/dev/null || break
            sleep 0.1
        done
        kill -KILL "$pid" 2>/dev/null || true
        wait "$pid" 2>/dev/null || true
    done
    if [ "$verdict" != PASS ] && [ -n "$work" ] && [ -d "$work" ]; then
        for log in "$work"/log/*.log; do
            [ -f "$log" ] || continue
            echo "----- last lines of $log"
            tail -n 20 "$log"
        done
    fi
    [ -n "$work" ] && rm -rf "$work"
    [ "$code" -eq 0 ] || verdict="FAIL"
    say "total time $((SECONDS - started)) s"
    if [ "$verdict" = PASS ]; then
        echo "PASS: ballast study --slurm on a one-node Slurm cluster gives the study.csv of the local run"
    else
        echo "FAIL: ballast study --slurm on a one-node Slurm cluster (see above)"
        [ "$code" -ne 0 ] || code=1
    fi
    exit "$code"
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

fail() {
    say "error: $*" >&2
    exit 1
}

[ -x "$ballast" ] || fail "$ballast: no ballast binary (build it: cargo build --release -p ballast-cli, or give its path)"
ballast="$(cd "$(dirname "$ballast")" && pwd)/$(basename "$ballast")"
[ "$(id -u)" -eq 0 ] || fail "run as root (it installs packages and starts slurmd as root)"
command -v python3 >/dev/null || fail "python3 is needed (it compares the two study.csv files)"

# ---- Packages, where missing.
missing=()
for pair in slurmctld:slurm-wlm slurmd:slurm-wlm sbatch:slurm-wlm munged:munge; do
    command -v "${pair%%:*}" >/dev/null 2>&1 || missing+=("${pair#*:}")
done
if [ ${#missing[@]} -gt 0 ]; then
    mapfile -t missing < <(printf '%s\n' "${missing[@]}" | sort -u)
    say "installing ${missing[*]}"
    export DEBIAN_FRONTEND=noninteractive
    if ! apt-get install -y -qq "${missing[@]}" >/dev/null 2>&1; then
        apt-get update -qq
        apt-get install -y -qq "${missing[@]}" >/dev/null
    fi
fi
if [ ! -s /etc/munge/munge.key ]; then
    say "creating /etc/munge/munge.key"
    mkdir -p /etc/munge
    if command -v mungekey >/dev/null 2>&1; then
        mungekey --create --keyfile=/etc/munge/munge.key
    else
        dd if=/dev/urandom of=/etc/munge/munge.key bs=1024 count=1 status=none
    fi
    chmod 600 /etc/munge/munge.key
fi

# ---- The temp dir: munged wants its socket's directories searchable by all and its key owned
# by the user it runs as (root here), hence a 0755 dir and a copy of the key.
work="$(mktemp -d /tmp/ballast-slurm.XXXXXX)"
chmod 755 "$work"
mkdir -p "$work/munge" "$work/state" "$work/spool" "$work/log" "$work/study"
chmod 755 "$work/munge"
install -m 600 /etc/munge/munge.key "$work/munge/munge.key"
socket="$work/munge/munge.socket"

munged -F --socket="$socket" --key-file="$work/munge/munge.key" --pid-file="$work/munge/munged.pid" \
    --seed-file="$work/munge/munged.seed" >"$work/log/munged.log" 2>&1 &
pids+=($!)
for _ in $(seq 50); do
    [ -S "$socket" ] && break
    sleep 0.1
done
munge -S "$socket" -n | unmunge -S "$socket" >/dev/null || fail "munged does not answer on $socket"

# ---- slurm.conf: this host as the one node, with what `slurmd -C` finds, one partition.
host="$(hostname -s)"
node_line="$(slurmd -C | head -n 1)"
node_line="NodeName=$host ${node_line#NodeName=* }"
partition=ballastcheck
# Ports off Slurm's defaults (6817, 6818) so that an installed Slurm is left alone.
ctld_port=$((17000 + RANDOM % 2000))
cat >"$work/slurm.conf" <<EOF
ClusterName=ballastcheck
SlurmctldHost=$host
SlurmUser=root
SlurmdUser=root
SlurmctldPort=$ctld_port
SlurmdPort=$((ctld_port + 1))
AuthType=auth/munge
AuthInfo=socket=$socket
CredType=cred/munge
StateSaveLocation=$work/state
SlurmdSpoolDir=$work/spool
SlurmctldPidFile=$work/slurmctld.pid
SlurmdPidFile=$work/slurmd.pid
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SchedulerType=sched/backfill
SwitchType=switch/none
MpiDefault=none
JobCompType=jobcomp/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
ReturnToService=2
SlurmctldTimeout=30
SlurmdTimeout=30
$node_line State=UNKNOWN
PartitionName=$partition Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
export SLURM_CONF="$work/slurm.conf"

# In the foreground (-D) and without a LogFile, each daemon logs to its stderr: our log files.
slurmctld -D -i -f "$SLURM_CONF" >>"$work/log/slurmctld.log" 2>&1 &
pids+=($!)
slurmd -D -f "$SLURM_CONF" >>"$work/log/slurmd.log" 2>&1 &
pids+=($!)

say "waiting for node $host to be idle (at most $node_timeout s)"
deadline=$((SECONDS + node_timeout))
until [ "$(sinfo -h -n "$host" -o '%t' 2>/dev/null | head -n 1)" = idle ]; do
    for pid in "${pids[@]}"; do
        kill -0 "$pid" 2>/dev/null || fail "a daemon (pid $pid) exited"
    done
    [ $SECONDS -lt $deadline ] || fail "node $host not idle after $node_timeout s: $(sinfo -h -N 2>&1 | head -n 3)"
    sleep 0.5
done
say "cluster up after $((SECONDS - started)) s: $(sinfo -h -o '%P %D %t %c CPUs')"

# ---- The study: tests/scenes/study-tiny.toml (12 stones), two frictions x two seeds, each
# run 0.3 s of vibration (about a second of wall time).
cp "$repo/tests/scenes/study-tiny.toml" "$work/study/base.toml"
cat >"$work/study/study.toml" <<'EOF'
description = "tests/slurm/run.sh: two frictions, two seeds"
base = "base.toml"
seeds = 2
outputs = ["final_porosity"]

[[axis]]
key = "material.granite.friction"
values = [0.4, 0.8]
EOF
duration=0.3
slurm_dir="$work/on-slurm"
local_dir="$work/here"

say "submitting: ballast study --slurm"
submitted="$("$ballast" study "$work/study/study.toml" --out "$slurm_dir" --duration "$duration" --quiet \
    --slurm --partition "$partition" --time 00:10:00 --cpus-per-task 1)"
echo "$submitted"
job="$(sed -n 's/.*Submitted batch job \([0-9][0-9]*\).*/\1/p' <<<"$submitted")"
[ -n "$job" ] || fail "no job id in what ballast study --slurm printed"

say "waiting for job $job (at most $study_timeout s)"
deadline=$((SECONDS + study_timeout))
while [ -n "$(squeue -h -j "$job" 2>/dev/null)" ]; do
    [ $SECONDS -lt $deadline ] || fail "job $job still queued after $study_timeout s: $(squeue -h 2>&1 | head -n 5)"
    sleep 1
done
status="$("$ballast" study status "$slurm_dir")"
say "status: $status"
case "$status" in
    *"4 completed"*) ;;
    *) fail "not every run completed: $status; $(cat "$slurm_dir"/runs/*/run.log "$slurm_dir"/runs/slurm-*.log 2>/dev/null | tail -n 20)" ;;
esac
# Slurm's own log of each array task (#SBATCH --output): the tasks ran under Slurm.
task_logs=("$slurm_dir"/runs/slurm-"$job"_*.log)
[ ${#task_logs[@]} -eq 4 ] && [ -f "${task_logs[0]}" ] || fail "expected 4 task logs of job $job, found: ${task_logs[*]}"
"$ballast" study collect "$slurm_dir" >/dev/null

# As many jobs as cores (2 here): one thread per run, as the Slurm tasks (--cpus-per-task 1),
# so that `threads` is compared too.
jobs="$(nproc)"
say "the same study here: ballast study --jobs $jobs"
"$ballast" study "$work/study/study.toml" --out "$local_dir" --duration "$duration" --jobs "$jobs" --quiet

# ---- The comparison. Columns that legitimately differ between the two, by name:
#   run_wall_time_s, wall_time_s, fill_wall_time_s, main_wall_time_s, output_wall_time_s: wall
#     times (the clock,
#     not the simulation);
#   scene: the path of the run's scene, which names the study's output directory.
# Every other column (parameters, seed, status, message, and every number of summary.json,
# including threads) must be the same text in both.
excluded="run_wall_time_s wall_time_s fill_wall_time_s main_wall_time_s output_wall_time_s scene"
python3 - "$slurm_dir/study.csv" "$local_dir/study.csv" "$excluded" <<'EOF'
import csv, sys

on_slurm, here, excluded = sys.argv[1], sys.argv[2], set(sys.argv[3].split())
with open(on_slurm, newline="") as f:
    a = list(csv.DictReader(f))
with open(here, newline="") as f:
    b = list(csv.DictReader(f))
problems = []
if len(a) != 4 or len(b) != 4:
    problems.append(f"rows: {len(a)} on Slurm, {len(b)} here (4 expected)")
if a and b and list(a[0]) != list(b[0]):
    problems.append(f"columns differ: {list(a[0])} / {list(b[0])}")
for name in excluded:
    if a and name not in a[0]:
        problems.append(f"excluded column `{name}` is not in study.csv (the list is stale)")
compared = [c for c in (a[0] if a else []) if c not in excluded]
for ra, rb in zip(a, b):
    if ra["status"] != "completed":
        problems.append(f"{ra['run']}: status {ra['status']}")
    if ra["scene"].split("/")[-3:] != rb["scene"].split("/")[-3:]:
        problems.append(f"{ra['run']}: scene {ra['scene']} / {rb['scene']}")
    for c in compared:
        if ra[c] != rb[c]:
            problems.append(f"{ra['run']}: {c} = {ra[c]} on Slurm, {rb[c]} here")
if problems:
    print("\n".join("study.csv: " + p for p in problems), file=sys.stderr)
    sys.exit(1)
print(f"slurm-check: study.csv identical in {len(compared)} columns of {len(a)} runs "
      f"(excluded: {', '.join(sorted(excluded))})")
EOF
verdict=PASS
