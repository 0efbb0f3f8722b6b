"""Run one state point (no MPI here): a picklable function of the point and the base scene."""

from __future__ import annotations

import math
import time
import traceback
import warnings

import numpy as np

from solver import __version__ as solver_version
from solver.fom import FOM_KEYS
from solver.health import SolverWarning
from solver.provenance import git_commit

from .grid import Point

#: per-point numbers written to the results table besides the parameters
STEP_KEYS = (
    "accepted",
    "rejected",
    "iterations_mean",
    "dt_min",
    "dt_max",
    "force_evaluations",
    "contact_passes_mean",
)
OVERLAP_KEYS = ("run_max_pair_overlap", "final_max_pair_overlap", "run_max_wall_penetration")
RESULT_FLOATS = (
    tuple(f"fom_{k}" for k in FOM_KEYS)
    + ("fom_d_tar",)
    + tuple(f"dep_{k}" for k in FOM_KEYS)
    + tuple(f"steps_{k}" for k in STEP_KEYS)
    + OVERLAP_KEYS
    + ("ledger_drift_relative", "t_end", "wall_time_s")
)

_VERSION: str | None = None


def code_version() -> str:
    """The solver version that computes a row: package version and git commit."""
    global _VERSION
    if _VERSION is None:
        _VERSION = f"{solver_version}+{git_commit().replace('+dirty', '')}"
    return _VERSION


def run_point(point: Point, base: dict) -> tuple[dict, np.ndarray | None]:
    """(row, final positions (n, 3) or None). Never raises for a failing point.

    A failed point (it raised, or the run failed: NaN, diverged, ...) keeps NaN figures of
    merit: the state it stopped in is no result. Its step statistics, overlaps, drift and
    t_end are kept; they say how it failed. A timed-out point keeps the figures of the
    state it reached at t_end.
    """
    import solver

    start = time.perf_counter()
    row: dict = {k: math.nan for k in RESULT_FLOATS}
    row.update({"point_id": point.id, "status": "failed", "message": "", "version": code_version()})
    positions = None
    try:
        scene = point.scene(base)
        with warnings.catch_warnings():  # they are the run's own (result.warnings), not the sweep's
            warnings.simplefilter("ignore", SolverWarning)
            result = solver.run(scene)
        row["status"] = result.status
        row["message"] = result.message
        if result.status != "failed":  # a failed run's state is no result: its figures stay NaN
            for k in FOM_KEYS:
                row[f"fom_{k}"] = float(result.fom[k])
                row[f"dep_{k}"] = float(result.fom_deposited[k])
        row["fom_d_tar"] = float(result.fom["d_tar"])
        for k in STEP_KEYS:
            row[f"steps_{k}"] = float(result.steps[k])
        for k in OVERLAP_KEYS:
            row[k] = float(result.overlap[k])
        row["ledger_drift_relative"] = float(result.ledger["drift_relative"])
        row["t_end"] = float(result.t)
        if result.status == "done":
            positions = np.ascontiguousarray(result.positions)
    except Exception as exc:  # a failing point is recorded, the sweep goes on
        last = traceback.extract_tb(exc.__traceback__)[-1] if exc.__traceback__ else None
        where = f" ({last.filename.rsplit('/', 1)[-1]}:{last.lineno})" if last else ""
        row["status"] = "failed"
        row["message"] = f"{type(exc).__name__}: {exc}{where}"
    row["wall_time_s"] = time.perf_counter() - start
    return row, positions
