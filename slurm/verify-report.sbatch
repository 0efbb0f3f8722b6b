#!/bin/bash
# The full verification report (python -m verify report) as a batch job.
#
#   sbatch slurm/verify-report.sbatch [OUT_DIR] [more verify options, e.g. --quick]
#   PYTHON=/path/to/venv/bin/python sbatch slurm/verify-report.sbatch report-$(date +%F)
#
# OUT_DIR defaults to ./report (relative to the submission folder); the log is
# verify-report-<jobid>.log there. The report runs its cases on one process: ask for more
# time rather than more tasks. PYTHON defaults to the python3 on PATH at submission (sbatch
# exports the environment), so submit with the project's virtual environment activated or
# name its interpreter in PYTHON. Exit status: verify's (0 every case passes, 1 some fail,
# 2 bad arguments).
#SBATCH --job-name=verify-report
#SBATCH --nodes=1
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=1
#SBATCH --time=04:00:00
#SBATCH --output=verify-report-%j.log
# Add --partition=..., --account=... here or on the sbatch command line.
set -uo pipefail

PYTHON=${PYTHON:-python3}
OUT_DIR=${1:-report}
shift || true

export OMP_NUM_THREADS=1
# export NUMBA_CACHE_DIR=/shared/project/numba-cache   # compiled kernels on a shared file system

echo "[$(date '+%F %T')] verify report job ${SLURM_JOB_ID:-?} on $(hostname): $("$PYTHON" --version 2>&1) -> $OUT_DIR"
"$PYTHON" -m verify report --out "$OUT_DIR" "$@"
rc=$?
echo "[$(date '+%F %T')] verify report finished with exit status $rc: $OUT_DIR/index.html"
exit "$rc"
