#!/bin/bash
# A long sweep that checkpoints and requeues itself before its time limit.
#
# Rendered by `python -m sweep submit SWEEP.toml --out results.h5 --requeue ...` (the {{...}}
# fields: validated, #SBATCH values double-quoted, shell values shlex-quoted); a copy is kept
# next to the results file (results.h5.sbatch), the log is results.h5.slurm-<jobid>.log, and
# every run of the job appends to it.
#
# How it works: Slurm sends SIGUSR1 to this script (B:) {{SIGNAL_LEAD}} s before the time limit
# (it can come up to ~60 s earlier than asked). The trap forwards it to the sweep, which hands
# out no more points, lets in-flight points finish within --grace, flushes the HDF5 file and
# exits 3 ("checkpointed, requeue me"). The script then runs `scontrol requeue` (this job is
# submitted with --requeue; where that fails it resubmits itself with sbatch), and the next
# run resumes from the file. The job ends when the sweep exits 0 (every point done) or 1 (some
# points failed or timed out), or 2 (refused). A SIGTERM that is not the time limit (scancel)
# checkpoints too but is not requeued: run the job again to resume.
#SBATCH --job-name={{JOB_NAME}}
#SBATCH --nodes={{NODES}}
#SBATCH --ntasks-per-node={{NTASKS_PER_NODE}}
#SBATCH --cpus-per-task=1
#SBATCH --time={{TIME}}
#SBATCH --output={{LOG}}
#SBATCH --open-mode=append
#SBATCH --requeue
#SBATCH --signal=B:USR1@{{SIGNAL_LEAD}}
{{OPTIONAL_SBATCH}}
set -uo pipefail

PYTHON={{PYTHON}}
SWEEP={{SWEEP}}
OUT={{OUT}}
SCRIPT={{SCRIPT}}
GRACE_MAX={{GRACE}}
MAX_REQUEUES=${SWEEP_MAX_REQUEUES:-{{MAX_REQUEUES}}}
# runs before this one: requeues (Slurm counts them) plus resubmissions (counted here)
RUN=$(( ${SLURM_RESTART_COUNT:-0} + ${SWEEP_RESUBMITTED:-0} ))
STARTED=$(date +%s)

export OMP_NUM_THREADS=1       # one rank per core, one numba thread per rank
# export NUMBA_CACHE_DIR=/shared/project/numba-cache   # a shared file system on a cluster
# export HDF5_USE_FILE_LOCKING=FALSE                   # Lustre/NFS; the sweep keeps its own lock

log() { echo "[$(date '+%F %T')] sweep job ${SLURM_JOB_ID} run $((RUN + 1)): $*"; }
# "RESULTS DONE TOTAL OUTCOME": points with a result (any status), points done, points
# planned, outcome of the sweep run started by this script (none if it never started)
sweep_state() { "$PYTHON" -m sweep.submit state "$OUT" --since "$STARTED" 2>/dev/null || echo "0 0 0 none"; }

STOP_SIGNAL=""      # USR1: time-limit warning (requeue); TERM: scancel or the limit itself
REQUEUED=0
SRUN_PID=""
NEXT_FORWARD=0
on_signal() {
    (( REQUEUED )) && return 0   # the TERM that `scontrol requeue` sends to this run
    if [[ -z "$STOP_SIGNAL" || "$1" == TERM ]]; then STOP_SIGNAL=$1; fi
    log "received SIG$1; asking the sweep to checkpoint"
    # srun forwards the signal to every rank; the sweep treats USR1 and TERM alike
    [[ -z "$SRUN_PID" ]] || kill -s USR1 "$SRUN_PID" 2>/dev/null || true
    NEXT_FORWARD=$(( SECONDS + 10 ))
}
trap 'on_signal USR1' USR1
trap 'on_signal TERM' TERM

# In-flight points may take the grace period after the signal; after a SIGTERM Slurm kills
# everything KillWait seconds later, so the grace stays below that too.
KILL_WAIT=$(scontrol show config 2>/dev/null | awk '$1 == "KillWait" {print $3; exit}')
[[ "$KILL_WAIT" =~ ^[0-9]+$ ]] || KILL_WAIT=30
GRACE=$(( KILL_WAIT > 15 ? KILL_WAIT - 10 : 5 ))
(( GRACE <= GRACE_MAX )) || GRACE=$GRACE_MAX

read -r RESULTS_BEFORE _ TOTAL _ < <(sweep_state)
log "${SLURM_NTASKS} ranks on ${SLURM_JOB_NODELIST}; $RESULTS_BEFORE/$TOTAL points already in $OUT; grace ${GRACE} s"

if (( RUN > 0 )) && [[ -z "$STOP_SIGNAL" ]]; then
    # MPICH names its shared-memory segment after the PMI name, <jobid>.<step> under srun:
    # the same again in a requeued run, which then opens a segment that a killed rank of an
    # earlier run left in /dev/shm and fails in MPI_Init. Remove this user's unused ones.
    srun --ntasks="${SLURM_JOB_NUM_NODES:-1}" --ntasks-per-node=1 \
        "$PYTHON" -m sweep.submit clean-shm || true
fi
if [[ -n "$STOP_SIGNAL" ]]; then
    rc=3   # the warning came before the sweep started: nothing to run in this allocation
else
    # --mpi=pmi2: the PMI that the MPI under mpi4py speaks (pip's MPICH: pmi2; pmix is not
    # available here). Plain srun would start N independent copies (refused: exit 2).
    # In the background, so that the trap runs at once (bash defers traps while a
    # foreground command runs).
    srun --mpi=pmi2 --kill-on-bad-exit=1 \
        "$PYTHON" -m sweep run "$SWEEP" --out "$OUT" --grace "$GRACE" &
    SRUN_PID=$!
    # Poll rather than block in `wait`, so that a checkpoint request is sent again every
    # 10 s until the sweep ends: one that reaches the sweep while it is still starting up
    # (importing, compiling) can be lost before its handlers are installed.
    while kill -0 "$SRUN_PID" 2>/dev/null; do
        if [[ -n "$STOP_SIGNAL" ]] && (( SECONDS >= NEXT_FORWARD )); then
            kill -s USR1 "$SRUN_PID" 2>/dev/null || true
            NEXT_FORWARD=$(( SECONDS + 10 ))
        fi
        sleep 1 &
        wait $! 2>/dev/null
    done
    wait "$SRUN_PID"
    rc=$?
fi

read -r RESULTS DONE TOTAL OUTCOME < <(sweep_state)
if (( rc > 3 )) && [[ "$OUTCOME" == completed ]]; then
    # rank 0 wrote everything and ended the run; a rank failed on the way out (MPI_Finalize)
    rc=$(( TOTAL > 0 && DONE >= TOTAL ? 0 : 1 ))
    log "srun exit status reports a rank killed after the sweep completed: treated as $rc"
fi
case $rc in
    0) log "sweep complete: $DONE/$TOTAL points done"; exit 0 ;;
    1) log "sweep ended with failed or timed-out points ($DONE/$TOTAL done): python -m sweep table"
       exit 1 ;;
    2) log "sweep refused (see the error above); not requeued"; exit 2 ;;
    3) ;;
    *)
        if [[ "$OUTCOME" == checkpointed ]]; then
            log "srun exit status $rc after rank 0 checkpointed (ranks killed on the way out): treated as 3"
        elif [[ -n "$STOP_SIGNAL" ]]; then
            # killed by the forwarded signal before its handlers were installed (start-up):
            # every finished point is flushed to the file, so resuming is safe
            log "sweep died (exit status $rc) on the forwarded signal before it could checkpoint: treated as 3"
        else
            log "sweep died (exit status $rc) without a checkpoint request; not requeued"
            printf 'resume with:  sbatch %q\n' "$SCRIPT"
            exit "$rc"
        fi
        rc=3 ;;
esac

# rc 3: checkpointed
if [[ "$STOP_SIGNAL" == TERM ]]; then
    # the time limit itself (the warning came too late or was lost): JobState=TIMEOUT, or
    # COMPLETING with Reason=TimeLimit; anything else is a cancel (Reason=None)
    state=$(scontrol show job "$SLURM_JOB_ID" -o 2>/dev/null | grep -o 'JobState=[A-Z_]* Reason=[A-Za-z_]*')
    if [[ "$state" != *TIMEOUT* && "$state" != *Reason=TimeLimit* ]]; then
        log "checkpointed after SIGTERM (${state:-job state unknown}: cancelled); not requeued ($RESULTS/$TOTAL points)"
        printf 'resume with:  sbatch %q\n' "$SCRIPT"
        exit 3
    fi
    log "SIGTERM of the time limit ($state)"
fi
if (( TOTAL > 0 && RESULTS >= TOTAL )); then
    log "every point has a result after the checkpoint: done"
    exit 0
fi
if (( RUN >= MAX_REQUEUES )); then
    log "checkpointed ($RESULTS/$TOTAL points); already requeued $RUN times (SWEEP_MAX_REQUEUES=$MAX_REQUEUES): stopping"
    exit 3
fi
if (( RUN > 0 && RESULTS <= RESULTS_BEFORE )); then
    log "checkpointed with no point finished in this run (a point longer than the time limit?): stopping"
    exit 3
fi

log "checkpointed ($RESULTS/$TOTAL points have a result): requeueing"
REQUEUED=1
if scontrol requeue "$SLURM_JOB_ID"; then
    # Slurm holds a requeued job for about two minutes (PENDING, Reason=BeginTime) before
    # the next run can start; the job id, the log and the results file stay the same
    log "requeued"
    exit 0
fi
log "scontrol requeue failed: resubmitting the script"
if env -u SLURM_RESTART_COUNT SWEEP_RESUBMITTED=$((RUN + 1)) \
        sbatch --export=ALL --dependency="afterany:${SLURM_JOB_ID}" "$SCRIPT"; then
    exit 0
fi
log "resubmission failed too"
printf 'resume with:  sbatch %q\n' "$SCRIPT"
exit 3
