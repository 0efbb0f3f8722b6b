"""Particle states for ParaView: VTKHDF (one file, time steps inside) or VTK XML PolyData
(``.vtp`` per time step plus a ``.pvd`` time series), written with numpy and h5py only.

What is written per time step: the particle centres as points (one vertex cell each, so
every ParaView representation shows them) and the point arrays

    radius (m), charge (C), deposited (0/1: touching the wall within the contact skin,
    docs/model.md section 6), wall_distance (m, of the centre from the wall), and where
    known velocity (m/s, 3 components) and id (the particle's index in the scene);

the time of each step is the time series' time (VTKHDF ``Steps/Values``, the ``.pvd``
``timestep``, a ``TimeValue`` field array in each ``.vtp``).

Sources: a solver run (:func:`frames_from_result` for a ``RunResult``,
:func:`frames_from_run_file` for its HDF5 file: its snapshots and final state) and a sweep
point (:func:`frames_from_sweep_point`: the final positions the results file keeps, or a
recomputation of the point for velocities, ids and snapshots). :func:`write` picks the
format from the file name: ``.vtkhdf`` (or ``.hdf``) VTKHDF, needs ParaView 5.12 or later
for particles (PolyData); ``.pvd`` a time series of ``.vtp`` files in a folder beside it,
and ``.vtp`` one state (the last), both readable by any ParaView.

In ParaView: File > Open the file, Apply; the representation "Point Gaussian" (shader
preset "Sphere", "Scale By Array" ``radius``, "Use Scale Function" off) draws the spheres
at their size; colour by ``deposited``, ``wall_distance`` or ``velocity``; the time controls
step through the snapshots.

The writers and the frames of a solver run live in :mod:`solver.vtk` (``solver run --vtk``
uses them too); this module adds the sweep point and ``python -m sweep export``.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import h5py
import numpy as np

from solver import vtk as _vtk
from solver.vtk import (  # noqa: F401  (re-exported: the writers live in the solver)
    VTKHDF_VERSION,
    Frame,
    _frame,
    frames_from_result,
    frames_from_run_file,
    per_particle,
    write_pvd,
    write_vtkhdf,
    write_vtp,
)

from .grid import SweepError


def write(path: str | Path, frames: list[Frame]) -> list[Path]:
    """Write ``frames`` in the format the suffix of ``path`` names; returns what was written."""
    try:
        return _vtk.write(path, frames)
    except ValueError as exc:
        raise SweepError(f"--out {exc}") from None


def _sweep_row(path: str | Path, point: str):
    from .frame import load

    frame = load(path)
    rows = frame[(frame["point_id"] == point) | (frame["index"].astype(str) == str(point))]
    if rows.empty:
        raise SweepError(
            f"point '{point}' is not in {path} (give a point id or index of `sweep table --replicas`)"
        )
    row = rows.iloc[-1]
    if row["status"] != "done":
        raise SweepError(f"point '{point}' is not done (status {row['status']})")
    return row


def frames_from_sweep_point(
    path: str | Path, point: str, rerun: bool = False, snapshot_every: int = 0, log=print
) -> list[Frame]:
    """The final state of a done sweep point (by id or index).

    The results file keeps the final positions only: radius and charge come from the
    point's resolved scene (when they are the same for every particle, or when no particle
    was removed), the deposited flag from the wall. ``rerun=True`` computes the point again
    (deterministic: the same positions, checked against the stored ones) for velocities,
    ids and, with ``snapshot_every`` > 0, snapshots every that many steps.
    """
    from .frame import definition

    row = _sweep_row(path, point)
    sw = definition(path)
    if sw is None:
        raise SweepError(
            f"{path}: the sweep's base scene cannot be resolved here (a scene file that is not "
            f"next to the results file); radius, charge and the wall are unknown"
        )
    index = int(row["index"])
    planned = [p for p in sw.points if p.index == index]
    if not planned or planned[0].seed != int(row["seed"]):
        raise SweepError(f"{path}: point {index} of the stored definition does not match the results")
    scene = planned[0].scene(sw.base_dict)
    with h5py.File(path, "r", locking=False) as f:
        start, count = int(row["positions_offset"]), int(row["positions_count"])
        stored = f["positions"][start : start + count]
    if rerun:
        import solver

        if snapshot_every:
            scene = scene.replace(**{"output.snapshot_every": int(snapshot_every)})
        log(
            f"computing point {index} again ({scene.particles.count or len(scene.particles.positions)} "
            f"particles, {scene.duration:g} s) ..."
        )
        result = solver.run(scene)
        frames = frames_from_result(result)
        final = frames[-1].positions
        diff = float(np.abs(final - stored).max()) if final.shape == stored.shape else math.inf
        if diff > 1e-9:
            print(
                f"warning: the recomputed point differs from the stored one (largest difference "
                f"{diff:.3g} m; the results file was written by {row['version']})",
                file=sys.stderr,
            )
        return frames
    radius_all, charge_all = per_particle(scene)
    if count == radius_all.size:
        radius, charge, ids = radius_all, charge_all, np.arange(count)
    elif np.all(radius_all == radius_all[0]) and np.all(charge_all == charge_all[0]):
        radius, charge, ids = np.full(count, radius_all[0]), np.full(count, charge_all[0]), None
    else:
        raise SweepError(
            f"point {index}: particles of different sizes were removed, so the stored positions "
            f"cannot be matched to their radii; use --rerun"
        )
    fr = _frame(scene, float(row["t_end"]), stored, None, None, radius=radius, charge=charge)
    if ids is not None:
        fr.arrays["id"] = ids
    return [fr]


def export(
    source: str | Path,
    out: str | Path,
    point: str | None = None,
    rerun: bool = False,
    snapshot_every: int = 0,
    log=print,
) -> list[Path]:
    """``python -m sweep export``: a run file or a point of a sweep results file to ParaView."""
    source = Path(source)
    try:
        with h5py.File(source, "r", locking=False) as f:
            kind = f.attrs.get("format")
    except OSError as exc:
        raise SweepError(f"'{source}': cannot read it ({' '.join(str(exc).split())})") from None
    if kind == "solver-run-1":
        if point is not None:
            raise SweepError(f"'{source}' is a single run: give no point")
        frames = frames_from_run_file(source)
    elif kind == "sweep-1":
        if point is None:
            raise SweepError(
                f"'{source}' is a sweep: name the point (an id or index of `sweep table --replicas`)"
            )
        frames = frames_from_sweep_point(source, point, rerun, snapshot_every, log=log)
    else:
        raise SweepError(f"'{source}' is neither a sweep results file nor a solver run file")
    return write(out, frames)
