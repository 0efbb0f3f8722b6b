"""Results as a pandas DataFrame: ``sweep.load(path)``."""

from __future__ import annotations

import math
from pathlib import Path

import h5py
import numpy as np
import pandas as pd

from .grid import SweepError
from .store import FORMAT


def load(path: str | Path, history: bool = False) -> pd.DataFrame:
    """One row per point (its latest result), ordered as the sweep defines them.

    Columns: point_id, index, seed, replica, the axis parameters (E_x .. B_z,
    restitution_law/e0/e_min/v_star, other axes by their dotted key), status, message,
    attempts, version, rank, host, finished, the figures of merit of the remaining
    (``fom_*``) and of the deposited particles (``dep_*``), step statistics (``steps_*``),
    overlaps, ``ledger_drift_relative``, ``t_end``, ``wall_time_s``. ``history=True``
    keeps every row (retries included) in the order written.
    """
    path = Path(path)
    try:
        # no HDF5 file lock: the table can be read while a sweep is writing it (every row
        # is flushed when written)
        with h5py.File(path, "r", locking=False) as f:
            if f.attrs.get("format") != FORMAT:
                raise SweepError(f"'{path}' is not a sweep results file")
            if "results" not in f:
                raise SweepError(
                    f"'{path}' is a sweep file without results (left half-created by an older "
                    f"version; run the sweep again to rebuild it)"
                )
            table = f["results"][()]
    except OSError as exc:
        raise SweepError(f"results file '{path}': cannot read it ({' '.join(str(exc).split())})") from None
    frame = pd.DataFrame({name: _column(table[name]) for name in table.dtype.names})
    if history or frame.empty:
        return frame
    frame = frame.drop_duplicates("point_id", keep="last").sort_values("index").reset_index(drop=True)
    return frame


def _column(values: np.ndarray):
    if values.dtype.kind == "S":
        return [v.decode() for v in values]
    if values.dtype.kind == "O":
        return [v.decode() if isinstance(v, bytes) else v for v in values]
    return values


def definition(path: str | Path):
    """The sweep definition stored in a results file (:class:`sweep.grid.Sweep`), or None.

    The file keeps the sweep's TOML text; its base scene (a preset, or a scene file looked
    up next to the results file) is resolved again here. None when that fails (a base
    scene file that is not there any more)."""
    import tomllib

    from .grid import parse_sweep

    try:
        with h5py.File(path, "r", locking=False) as f:
            text = f.attrs.get("sweep_toml")
        if not isinstance(text, str):
            return None
        return parse_sweep(tomllib.loads(text), text, base_dir=Path(path).resolve().parent)
    except (OSError, ValueError, KeyError):
        return None


def point_scenes(path: str | Path) -> dict:
    """{point index: resolved solver Scene} of every planned point ({} if the definition
    cannot be resolved, see :func:`definition`). Keyed by the point's index in the sweep,
    not its id: an id is a hash of the resolved scene, which changes when a later solver
    version adds a scene key."""
    sw = definition(path)
    if sw is None:
        return {}
    out = {}
    for p in sw.points:
        try:
            out[p.index] = p.scene(sw.base_dict)
        except ValueError:
            continue
    return out


def wall_geometry(path: str | Path, frame: pd.DataFrame) -> pd.DataFrame:
    """Per row of ``frame``: the wall's ``wall_x`` (m) and ``wall_facing`` (-1, +1) and the
    particle radius ``radius`` (m, the scene's uniform radius), from the resolved points;
    NaN where the definition cannot be resolved or the scene has no wall."""
    scenes = point_scenes(path)
    rows = []
    for index, seed in zip(frame["index"], frame["seed"], strict=True):
        scene = scenes.get(int(index))
        if scene is not None and scene.seed != int(seed):
            scene = None  # the definition does not match the file
        wall = getattr(scene, "wall", None)
        radius = scene.particles.radius if scene is not None else math.nan
        rows.append(
            (
                wall.x if wall is not None else math.nan,
                float(wall.facing) if wall is not None else math.nan,
                radius,
            )
        )
    return pd.DataFrame(rows, columns=["wall_x", "wall_facing", "radius"], index=frame.index)


def positions(path: str | Path, point_id: str) -> np.ndarray:
    """Final positions (n, 3) in m of a done point (its latest row)."""
    with h5py.File(path, "r", locking=False) as f:
        res = f["results"]
        ids = res["point_id"]
        rows = np.nonzero(ids == point_id.encode())[0]
        if rows.size == 0:
            raise SweepError(f"point '{point_id}' is not in {path}")
        rec = res[int(rows[-1])]
        if rec["status"] != b"done":
            raise SweepError(f"point '{point_id}' is not done (status {rec['status'].decode()})")
        start, count = int(rec["positions_offset"]), int(rec["positions_count"])
        return f["positions"][start : start + count]
