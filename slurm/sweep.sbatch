#!/bin/bash
# A sweep as one MPI job over one or more nodes.
#
# Rendered by `python -m sweep submit SWEEP.toml --out results.h5 ...`, which fills in the
# {{...}} fields (validated, #SBATCH values double-quoted, shell values shlex-quoted) and
# keeps a copy next to the results file (results.h5.sbatch). The job's log goes next to the
# results file too (results.h5.slurm-<jobid>.log). See README, "Running on a cluster".
#
# Exit status: the sweep's own: 0 every point done, 1 some points failed or timed out,
# 2 refused (bad sweep file, mis-launch, results file in use or of another sweep),
# 3 checkpointed (cancelled or hit the time limit: submit the same script again to resume).
#SBATCH --job-name={{JOB_NAME}}
#SBATCH --nodes={{NODES}}
#SBATCH --ntasks-per-node={{NTASKS_PER_NODE}}
#SBATCH --cpus-per-task=1
#SBATCH --time={{TIME}}
#SBATCH --output={{LOG}}
#SBATCH --open-mode=append
{{OPTIONAL_SBATCH}}
set -uo pipefail

PYTHON={{PYTHON}}
SWEEP={{SWEEP}}
OUT={{OUT}}
SCRIPT={{SCRIPT}}
GRACE_MAX={{GRACE}}
STARTED=$(date +%s)

# One rank per core, one numba thread per rank (the sweep sets numba's threads itself).
export OMP_NUM_THREADS=1
# On a cluster, point the numba cache at a shared file system: rank 0 compiles, the other
# ranks (on every node) then load the cached kernels instead of compiling them again.
# export NUMBA_CACHE_DIR=/shared/project/numba-cache
# On Lustre or NFS, HDF5's own file locking often fails; the sweep keeps its own lock file.
# export HDF5_USE_FILE_LOCKING=FALSE

# After SIGTERM (scancel, time limit) Slurm waits KillWait seconds before SIGKILL: in-flight
# points get that long, less a margin, to finish before the sweep flushes and exits 3.
KILL_WAIT=$(scontrol show config 2>/dev/null | awk '$1 == "KillWait" {print $3; exit}')
[[ "$KILL_WAIT" =~ ^[0-9]+$ ]] || KILL_WAIT=30
GRACE=$(( KILL_WAIT > 15 ? KILL_WAIT - 10 : 5 ))
(( GRACE <= GRACE_MAX )) || GRACE=$GRACE_MAX

echo "[$(date '+%F %T')] sweep job ${SLURM_JOB_ID}: ${SLURM_NTASKS} ranks on ${SLURM_JOB_NODELIST}; $SWEEP -> $OUT"

# --mpi=pmi2: the process-management interface the MPI under mpi4py speaks (pip's MPICH and
# most MPICH/Intel MPI builds: pmi2; pmix is not available here; Open MPI builds often want
# --mpi=pmix). A plain `srun` without the right --mpi starts N independent one-rank copies,
# which the sweep's launch check refuses (exit 2, "mis-launched"). `mpiexec` inside the job
# works as well: replace the srun line by  mpiexec -n "$SLURM_NTASKS" "$PYTHON" -m sweep run ...
srun --mpi=pmi2 --kill-on-bad-exit=1 \
    "$PYTHON" -m sweep run "$SWEEP" --out "$OUT" --grace "$GRACE"
rc=$?

if (( rc > 3 )); then
    # srun reports the worst task: ranks killed after rank 0 ended the run (on the way out,
    # in MPI_Finalize) show up as 137/143; rank 0's outcome is in the results file
    read -r _ n_done n_total outcome < <("$PYTHON" -m sweep.submit state "$OUT" --since "$STARTED" 2>/dev/null)
    case ${outcome:-none} in
        checkpointed) echo "srun exit status $rc after rank 0 checkpointed: treated as 3"; rc=3 ;;
        completed) rc=$(( n_total > 0 && n_done >= n_total ? 0 : 1 ))
                   echo "srun exit status reports a rank killed after the sweep completed: treated as $rc" ;;
    esac
fi
case $rc in
    0) echo "[$(date '+%F %T')] sweep complete: $OUT" ;;
    1) echo "[$(date '+%F %T')] sweep ended with failed or timed-out points: python -m sweep table $OUT" ;;
    2) echo "[$(date '+%F %T')] sweep refused (see the error above)" ;;
    3) printf '[%s] sweep checkpointed: resume with  sbatch %q  (or the same sweep command)\n' "$(date '+%F %T')" "$SCRIPT" ;;
    *) printf '[%s] sweep died (exit status %s); every finished point is in the file: resume with  sbatch %q\n' \
           "$(date '+%F %T')" "$rc" "$SCRIPT" ;;
esac
exit "$rc"
