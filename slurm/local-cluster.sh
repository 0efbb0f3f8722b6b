#!/usr/bin/env bash
# A single-node Slurm (Debian 12's Slurm 22.05, no systemd, no cgroups, no slurmdbd) for
# tests and CI; see the README section "Running on a cluster".
#
#   slurm/local-cluster.sh start [--yes]   install (apt) if needed, configure, start munge,
#                                          slurmctld and slurmd; a no-op when they are up
#   slurm/local-cluster.sh stop [--yes]    stop the daemons this script started
#   slurm/local-cluster.sh status          say whether the cluster answers (exit 0 if up)
#
# start and stop change the machine (packages, /etc/slurm/slurm.conf, daemons as root): they
# run only with CI=true in the environment or with --yes, and refuse otherwise. An existing
# slurm.conf that this script did not write is never touched (a real cluster's, say).
#
# Finished jobs are recorded by jobcomp/filetxt in $JOBCOMP_LOG (no slurmdbd, so no sacct).
set -euo pipefail

CONF=/etc/slurm/slurm.conf
MARK="# written by cluster-droplets slurm/local-cluster.sh"
LOGDIR=/var/log/slurm
JOBCOMP_LOG=$LOGDIR/jobcomp.log
PACKAGES=(slurmctld slurmd slurm-client munge)

say() { printf 'local-cluster: %s\n' "$*"; }
die() { printf 'local-cluster: error: %s\n' "$1" >&2; exit "${2:-1}"; }

usage() {
    echo "usage: $0 start|stop|status [--yes]" >&2
    exit 2
}

action=""
yes=0
for arg in "$@"; do
    case "$arg" in
        start|stop|status) [[ -z "$action" ]] || usage; action=$arg ;;
        --yes|-y) yes=1 ;;
        -h|--help) usage ;;
        *) usage ;;
    esac
done
[[ -n "$action" ]] || usage

allowed() { [[ "${CI:-}" == "true" || $yes -eq 1 ]]; }

require_permission() {
    allowed || die "refusing to '$action' a local Slurm on this machine: it installs packages, writes $CONF
and starts daemons as root. Run it with CI=true in the environment or with --yes." 3
    [[ $(id -u) -eq 0 ]] || die "'$action' needs root (it runs munged, slurmctld and slurmd)" 3
}

# ---------------------------------------------------------------- state
pid_alive() {  # pid_alive PIDFILE [NAME]: the pid file names a live process (of that name)
    local file=$1 name=${2:-} pid
    [[ -r "$file" ]] || return 1
    pid=$(<"$file")
    [[ "$pid" =~ ^[0-9]+$ ]] || return 1
    kill -0 "$pid" 2>/dev/null || return 1
    [[ -z "$name" ]] || grep -q "$name" "/proc/$pid/comm" 2>/dev/null
}

munge_up() { pid_alive /run/munge/munged.pid munged && munge -n 2>/dev/null | unmunge >/dev/null 2>&1; }
ctld_up() { pid_alive /run/slurmctld.pid slurmctld; }
slurmd_up() { pid_alive /run/slurmd.pid slurmd; }
answers() { command -v sinfo >/dev/null && timeout 10 sinfo -h -o '%T' 2>/dev/null | grep -Eq 'idle|mix|alloc'; }

status() {
    local ok=0
    if munge_up; then say "munged: up (pid $(</run/munge/munged.pid))"; else say "munged: down"; ok=1; fi
    if ctld_up; then say "slurmctld: up (pid $(</run/slurmctld.pid))"; else say "slurmctld: down"; ok=1; fi
    if slurmd_up; then say "slurmd: up (pid $(</run/slurmd.pid))"; else say "slurmd: down"; ok=1; fi
    if [[ $ok -eq 0 ]] && answers; then
        say "cluster answers:"
        sinfo 2>/dev/null | sed 's/^/  /'
        say "finished jobs are logged in $JOBCOMP_LOG"
        return 0
    fi
    [[ $ok -eq 0 ]] && say "daemons are up but the node is not idle/allocated yet"
    return 1
}

# ---------------------------------------------------------------- start
install_packages() {
    local missing=0
    for bin in /usr/sbin/slurmctld /usr/sbin/slurmd /usr/bin/sbatch /usr/sbin/munged; do
        [[ -x "$bin" ]] || missing=1
    done
    [[ $missing -eq 1 ]] || return 0
    command -v apt-get >/dev/null || die "Slurm is not installed and there is no apt-get to install it" 3
    say "installing ${PACKAGES[*]} (apt)"
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq
    # policy-rc.d or a missing init system may stop the packages' own service start: fine,
    # this script starts the daemons itself
    apt-get install -y -qq --no-install-recommends "${PACKAGES[@]}" >/dev/null
}

write_conf() {
    if [[ -e "$CONF" ]] && ! grep -qF "$MARK" "$CONF"; then
        die "$CONF exists and was not written by this script; not touching it (a real cluster?)" 3
    fi
    local cpus mem
    cpus=$(nproc)
    (( cpus >= 2 )) || cpus=2  # mpiexec -n 2 / srun -n 2 in the tests (slurmd then warns only)
    mem=$(awk '/^MemTotal:/ {printf "%d", $2 / 1024 * 0.9}' /proc/meminfo)
    (( mem >= 1000 )) || mem=1000
    local new
    new=$(cat <<EOF
$MARK; rewritten on every start
ClusterName=local
SlurmctldHost=localhost
AuthType=auth/munge
CredType=cred/munge
SlurmUser=slurm
SlurmdUser=root
SlurmctldPort=6817
SlurmdPort=6818
StateSaveLocation=/var/lib/slurm/slurmctld
SlurmdSpoolDir=/var/lib/slurm/slurmd
SlurmctldPidFile=/run/slurmctld.pid
SlurmdPidFile=/run/slurmd.pid
SlurmctldLogFile=$LOGDIR/slurmctld.log
SlurmdLogFile=$LOGDIR/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SwitchType=switch/none
MpiDefault=none
ReturnToService=2
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
# quick turnaround for tests: schedule (and requeue) without long waits
SchedulerParameters=sched_interval=5,bf_interval=5
KillWait=30
MinJobAge=600
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/filetxt
JobCompLoc=$JOBCOMP_LOG
NodeName=localhost CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=debug Nodes=localhost Default=YES MaxTime=INFINITE State=UP
EOF
)
    install -d -m 0755 "$(dirname "$CONF")"
    if [[ ! -e "$CONF" ]] || [[ "$(cat "$CONF")" != "$new" ]]; then
        printf '%s\n' "$new" > "$CONF"
        chmod 644 "$CONF"
        say "wrote $CONF (CPUs=$cpus RealMemory=$mem)"
    fi
}

make_dirs() {
    install -d -o munge -g munge -m 0755 /run/munge
    install -d -o munge -g munge -m 0700 /etc/munge /var/lib/munge /var/log/munge
    install -d -o slurm -g slurm -m 0755 /var/lib/slurm /var/lib/slurm/slurmctld "$LOGDIR"
    install -d -o root -g root -m 0755 /var/lib/slurm/slurmd
    touch "$JOBCOMP_LOG"
    chown slurm:slurm "$JOBCOMP_LOG"
    [[ -s /etc/munge/munge.key ]] || { say "creating the munge key"; mungekey --create --force; }
    chown munge:munge /etc/munge/munge.key
    chmod 0400 /etc/munge/munge.key
}

wait_for() {  # wait_for SECONDS DESCRIPTION COMMAND...
    local limit=$1 what=$2
    shift 2
    local end=$((SECONDS + limit))
    until "$@"; do
        (( SECONDS < end )) || return 1
        sleep 0.5
    done
    say "$what"
}

clean_shm() {
    # A clean slurmctld start (-c) numbers jobs from 1 again, and MPICH under srun names its
    # shared-memory segment after <jobid>.<step>: a new job would open the segment that a
    # killed rank of an earlier job with the same id left in /dev/shm and fail in MPI_Init.
    # Remove such segments: MPICH's, older than 10 minutes, mapped or open by no process.
    local f removed=0
    while IFS= read -r -d '' f; do
        grep -qsF -- "$f" /proc/[0-9]*/maps && continue
        find /proc/[0-9]*/fd -lname "$f" -print -quit 2>/dev/null | grep -q . && continue
        rm -f -- "$f" && removed=$((removed + 1))
    done < <(find /dev/shm -maxdepth 1 -type f \( -name 'mpich_shm_*' -o -name 'mpich_vci_*' \) -mmin +10 -print0 2>/dev/null)
    (( removed == 0 )) || say "removed $removed stale MPICH shared-memory segments from /dev/shm"
}

start() {
    require_permission
    if munge_up && ctld_up && slurmd_up && answers; then
        say "already up; nothing to do"
        return 0
    fi
    install_packages
    write_conf
    make_dirs
    if ! munge_up; then
        runuser -u munge -- /usr/sbin/munged --force
        wait_for 15 "munged started" munge_up || die "munged did not start (see /var/log/munge/munged.log)"
    fi
    if ! ctld_up; then
        clean_shm
        /usr/sbin/slurmctld -c  # -c: a clean start, no job state from an earlier cluster
        wait_for 30 "slurmctld started" ctld_up || die "slurmctld did not start (see $LOGDIR/slurmctld.log)"
    fi
    if ! slurmd_up; then
        /usr/sbin/slurmd -N localhost
        wait_for 30 "slurmd started" slurmd_up || die "slurmd did not start (see $LOGDIR/slurmd.log)"
    fi
    if ! wait_for 60 "node localhost is up" answers; then
        scontrol update NodeName=localhost State=RESUME >/dev/null 2>&1 || true
        wait_for 30 "node localhost resumed" answers || die "the node did not come up: $(sinfo -R 2>&1 | tail -n +2)"
    fi
    status
}

# ---------------------------------------------------------------- stop
stop_one() {  # stop_one PIDFILE NAME
    local file=$1 name=$2 pid
    pid_alive "$file" "$name" || { say "$name: not running"; return 0; }
    pid=$(<"$file")
    kill -TERM "$pid"
    for _ in $(seq 1 40); do
        kill -0 "$pid" 2>/dev/null || { say "$name stopped"; return 0; }
        sleep 0.25
    done
    kill -KILL "$pid" 2>/dev/null || true
    say "$name killed"
}

stop() {
    require_permission
    [[ ! -e "$CONF" ]] || grep -qF "$MARK" "$CONF" || die "$CONF was not written by this script; not stopping a cluster it did not start" 3
    stop_one /run/slurmd.pid slurmd
    stop_one /run/slurmctld.pid slurmctld
    stop_one /run/munge/munged.pid munged
}

case "$action" in
    start) start ;;
    stop) stop ;;
    status) status ;;
esac
