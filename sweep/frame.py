"""Results as a pandas DataFrame: ``sweep.load(path)``."""

from __future__ import annotations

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
        return f["positions"][start:start + count]
