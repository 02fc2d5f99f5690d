#!/usr/bin/env bash
# `make test-slurm`: run the two-participant test cohort through a one-node Slurm cluster on this
# machine and compare every result table with a local run of the same cohort (byte for byte).
#
#   1. installs Debian's slurm-wlm and munge with apt-get if they are missing (needs root/sudo);
#   2. starts munged (unless one already answers) and a one-node slurmctld + slurmd (own ports;
#      spool, logs and PID files under a temp dir; the slurm.conf is written to
#      /etc/slurm/slurm.conf, where srun inside a job looks, and an existing one is put back);
#   3. runs tests/config/tiny.yaml with the Slurm profile into one temp dir, locally into another;
#   4. compares every results/**/*.tsv (benchmark timings excluded), prints a summary;
#   5. stops the daemons it started (by PID) and exits non-zero on any difference.
#
# Environment: KEEP=1 keeps the temp dir; SLURM_TEST_PORT (default 16817) picks the controller
# port (slurmd uses the next one); CONFIG and SNAKEFILE override the cohort config and workflow.
set -euo pipefail

REPO=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
SNAKEMAKE=${SNAKEMAKE:-$REPO/.venv/bin/snakemake}
CONFIG=${CONFIG:-$REPO/tests/config/tiny.yaml}
SNAKEFILE=${SNAKEFILE:-$REPO/Snakefile}
PORT=${SLURM_TEST_PORT:-16817}
WORK=$(mktemp -d "${TMPDIR:-/tmp}/bdft-slurm-test.XXXXXX")
STARTED_PIDS=()          # daemons this script started, stopped again on exit
SYSTEM_CONF=""           # set once /etc/slurm/slurm.conf is ours, restored on exit
SUDO=""
if [ "$(id -u)" -ne 0 ]; then
    SUDO=sudo
fi

log() { printf '[test-slurm %s] %s\n' "$(date +%H:%M:%S)" "$*"; }

cleanup() {
    local rc=$?
    set +e
    for pid in "${STARTED_PIDS[@]}"; do
        [ -n "$pid" ] && $SUDO kill "$pid" 2>/dev/null
    done
    for pid in "${STARTED_PIDS[@]}"; do   # let them save state and free their ports
        for _ in $(seq 1 50); do
            kill -0 "$pid" 2>/dev/null || break
            sleep 0.2
        done
    done
    if [ -n "$SYSTEM_CONF" ]; then
        if [ -e "$SYSTEM_CONF.bdft-test-backup" ]; then
            $SUDO mv -f "$SYSTEM_CONF.bdft-test-backup" "$SYSTEM_CONF"
        else
            $SUDO rm -f "$SYSTEM_CONF"
        fi
    fi
    if [ "$rc" -eq 0 ] && [ "${KEEP:-0}" != 1 ]; then
        rm -rf "$WORK"
    else
        log "kept $WORK (logs in $WORK/log, runs in $WORK/slurm and $WORK/local)"
    fi
    exit "$rc"
}
trap cleanup EXIT

pid_from() {   # wait until a daemon wrote its PID file, print the PID
    local file=$1
    for _ in $(seq 1 50); do
        if [ -s "$file" ]; then cat "$file"; return 0; fi
        sleep 0.2
    done
    return 1
}

# --- 1. packages ---------------------------------------------------------------------------
if ! command -v slurmctld >/dev/null || ! command -v slurmd >/dev/null \
        || ! command -v sbatch >/dev/null || ! command -v munged >/dev/null; then
    log "installing slurm-wlm and munge (apt-get)"
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq slurm-wlm munge >/dev/null
fi
PATH=$PATH:/usr/sbin

# --- 2a. munge -----------------------------------------------------------------------------
if munge -n 2>/dev/null | unmunge >/dev/null 2>&1; then
    log "munged already running"
else
    if [ ! -s /etc/munge/munge.key ]; then
        log "creating /etc/munge/munge.key"
        $SUDO mungekey --create --keyfile=/etc/munge/munge.key 2>/dev/null \
            || $SUDO /usr/sbin/create-munge-key -f
        $SUDO chown munge:munge /etc/munge/munge.key
        $SUDO chmod 400 /etc/munge/munge.key
    fi
    $SUDO mkdir -p /run/munge /var/log/munge /var/lib/munge
    $SUDO chown munge:munge /run/munge /var/log/munge /var/lib/munge
    $SUDO rm -f /run/munge/munged.pid
    log "starting munged"
    $SUDO su -s /bin/sh munge -c /usr/sbin/munged
    STARTED_PIDS+=("$(pid_from /run/munge/munged.pid)")
    munge -n | unmunge >/dev/null
fi

# --- 2b. one-node Slurm cluster -------------------------------------------------------------
HOST=$(hostname -s)
CPUS=$(env -u OMP_NUM_THREADS -u OMP_THREAD_LIMIT nproc)  # nproc obeys OMP_NUM_THREADS, which the tests set to 1
MEM_MB=$(awk '/MemTotal/ {printf "%d", $2 / 1024 * 0.9}' /proc/meminfo)
mkdir -p "$WORK"/{etc,spool/ctld,spool/d,log,run}
# The executor's job step strips SLURM_* variables (SLURM_CONF too) before it calls srun, so
# srun inside a job only finds the configuration at its default place.
CONF=$WORK/etc/slurm.conf
cat >"$CONF" <<EOF
ClusterName=bdfttest
SlurmctldHost=$HOST(127.0.0.1)
SlurmctldPort=$PORT
SlurmdPort=$((PORT + 1))
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
StateSaveLocation=$WORK/spool/ctld
SlurmdSpoolDir=$WORK/spool/d
SlurmctldPidFile=$WORK/run/slurmctld.pid
SlurmdPidFile=$WORK/run/slurmd.pid
SlurmctldLogFile=$WORK/log/slurmctld.log
SlurmdLogFile=$WORK/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/none
MpiDefault=none
ReturnToService=2
MinJobAge=600
NodeName=$HOST NodeAddr=127.0.0.1 CPUs=$CPUS RealMemory=$MEM_MB State=UNKNOWN
PartitionName=main Nodes=$HOST Default=YES MaxTime=INFINITE State=UP
EOF
$SUDO mkdir -p /etc/slurm
if [ -e /etc/slurm/slurm.conf ]; then
    $SUDO cp -p /etc/slurm/slurm.conf /etc/slurm/slurm.conf.bdft-test-backup
fi
SYSTEM_CONF=/etc/slurm/slurm.conf
$SUDO cp "$CONF" "$SYSTEM_CONF"
unset SLURM_CONF
log "starting slurmctld and slurmd ($HOST, $CPUS CPUs, $MEM_MB MB, port $PORT)"
$SUDO slurmctld -c
STARTED_PIDS+=("$(pid_from "$WORK/run/slurmctld.pid")")
$SUDO slurmd
STARTED_PIDS+=("$(pid_from "$WORK/run/slurmd.pid")")
for i in $(seq 1 60); do
    state=$(sinfo -h -N -o %t 2>/dev/null | head -1 || true)
    [ "$state" = idle ] && break
    if [ "$i" -eq 60 ]; then
        log "node did not become idle (state '$state'); see $WORK/log"
        tail -20 "$WORK/log/slurmctld.log" "$WORK/log/slurmd.log" || true
        exit 1
    fi
    sleep 1
done
sinfo

# --- 3. the two runs -----------------------------------------------------------------------
export PYTHONHASHSEED=0 MPLBACKEND=Agg
common=(--snakefile "$SNAKEFILE" --configfile "$CONFIG" --nolock)

log "run 1/2: through Slurm into $WORK/slurm"
t0=$(date +%s)
if ! "$SNAKEMAKE" "${common[@]}" --directory "$WORK/slurm" \
        --profile "$REPO/workflow/profiles/slurm" \
        --profile "$REPO/workflow/profiles/slurm-local-test" >"$WORK/log/snakemake-slurm.log" 2>&1; then
    tail -60 "$WORK/log/snakemake-slurm.log"
    log "the Slurm run failed (log: $WORK/log/snakemake-slurm.log)"
    exit 1
fi
t_slurm=$(($(date +%s) - t0))
n_jobs=$(grep -c 'has been submitted with SLURM jobid' "$WORK/log/snakemake-slurm.log" || true)

log "run 2/2: locally into $WORK/local"
t0=$(date +%s)
if ! "$SNAKEMAKE" "${common[@]}" --directory "$WORK/local" --cores "$CPUS" \
        >"$WORK/log/snakemake-local.log" 2>&1; then
    tail -60 "$WORK/log/snakemake-local.log"
    log "the local run failed (log: $WORK/log/snakemake-local.log)"
    exit 1
fi
t_local=$(($(date +%s) - t0))

# --- 4. compare ------------------------------------------------------------------------------
tables() {  # result tables of one run, relative paths, without benchmark timings
    (cd "$1" && find results -name '*.tsv' -not -path '*/benchmarks/*' -not -path '*/bench/*' \
        | LC_ALL=C sort)
}
tables "$WORK/slurm" >"$WORK/tables-slurm.txt"
tables "$WORK/local" >"$WORK/tables-local.txt"
n_same=0
n_diff=0
if ! diff "$WORK/tables-slurm.txt" "$WORK/tables-local.txt" >"$WORK/tables.diff"; then
    log "the two runs wrote different sets of tables:"
    cat "$WORK/tables.diff"
    n_diff=$((n_diff + 1))
fi
while read -r table; do
    [ -f "$WORK/local/$table" ] || continue
    if cmp -s "$WORK/slurm/$table" "$WORK/local/$table"; then
        n_same=$((n_same + 1))
    else
        n_diff=$((n_diff + 1))
        log "DIFFERENT: $table"
        diff "$WORK/slurm/$table" "$WORK/local/$table" | head -5 || true
    fi
done <"$WORK/tables-slurm.txt"

echo
echo "Slurm test summary"
echo "  Slurm run:  $n_jobs jobs submitted with sbatch, ${t_slurm} s"
echo "  local run:  ${t_local} s"
echo "  tables:     $n_same identical, $n_diff different (of $(wc -l <"$WORK/tables-slurm.txt") written by Slurm)"
if [ "$n_same" -eq 0 ]; then
    log "FAIL: no result tables to compare"
    exit 1
fi
if [ "$n_diff" -ne 0 ]; then
    log "FAIL: the Slurm run's tables differ from the local run's"
    exit 1
fi
log "PASS: every result table of the Slurm run equals the local run's"
