"""One HDF5 file per run: the scene as TOML, provenance, results, final state.

Layout::

    /                 attrs: scene_toml, status, message, complete, t, wall_time_s,
                      provenance_json (package, git commit, versions, seed ...)
    /summary          attrs: json (fom, fom_deposited, steps, ledger, overlap,
                      timing, warnings, analysis: what ``run --json`` prints)
    /final/positions  (n, 3) m        /final/velocities (n, 3) m/s
    /final/radii (n,) m  /final/masses (n,) kg  /final/ids (n,)  /final/removed_ids
    /steps/dt         (accepted,) s   the accepted step sizes in order
    /ledger           (rows, 9)       attrs: columns
    /traces/<id>      (rows, 7)       t, x, y, z, vx, vy, vz
    /snapshots/<k>    attrs t; datasets ids, positions, velocities
"""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np

from .provenance import provenance
from .run import RunResult
from .scene import scene_from_toml


def write_result(result: RunResult, path: str | Path) -> Path:
    """Write a run to ``path`` (written to a temporary name, then renamed)."""
    path = Path(path)
    tmp = path.with_name(path.name + ".part")
    prov = provenance()
    prov["seed"] = str(result.scene.seed)
    with h5py.File(tmp, "w") as f:
        f.attrs["format"] = "solver-run-1"
        f.attrs["scene_toml"] = result.scene.to_toml()
        f.attrs["status"] = result.status
        f.attrs["message"] = result.message
        f.attrs["complete"] = bool(result.complete)
        f.attrs["t"] = result.t
        f.attrs["wall_time_s"] = result.wall_time_s
        f.attrs["provenance_json"] = json.dumps(prov)
        f.create_group("summary").attrs["json"] = json.dumps(result.to_json())
        final = f.create_group("final")
        final["positions"] = result.positions
        final["velocities"] = result.velocities
        final["radii"] = result.radii
        final["masses"] = result.masses
        final["ids"] = result.ids
        final["removed_ids"] = result.removed_ids
        f.create_group("steps")["dt"] = result.dt_series
        ledger = f.create_dataset("ledger", data=np.asarray(result.ledger["rows"], float))
        ledger.attrs["columns"] = json.dumps(result.ledger["columns"])
        traces = f.create_group("traces")
        for pid, rows in result.traces.items():
            traces[str(pid)] = np.asarray(rows, float)
        snaps = f.create_group("snapshots")
        for k, (t, ids, pos, vel) in enumerate(result.snapshots):
            g = snaps.create_group(f"{k:06d}")
            g.attrs["t"] = t
            g["ids"] = ids
            g["positions"] = pos
            g["velocities"] = vel
    tmp.replace(path)
    return path


def read_result(path: str | Path) -> dict:
    """Read a run file back: scene (a :class:`Scene`), summary, arrays, provenance."""
    with h5py.File(path, "r") as f:
        if f.attrs.get("format") != "solver-run-1":
            raise ValueError(f"'{path}' is not a solver run file (no format 'solver-run-1')")
        out = {
            "scene": scene_from_toml(f.attrs["scene_toml"]),
            "scene_toml": f.attrs["scene_toml"],
            "status": str(f.attrs["status"]),
            "message": str(f.attrs["message"]),
            "complete": bool(f.attrs["complete"]),
            "t": float(f.attrs["t"]),
            "provenance": json.loads(f.attrs["provenance_json"]),
            "summary": json.loads(f["summary"].attrs["json"]),
            "final": {k: f["final"][k][()] for k in f["final"]},
            "dt": f["steps/dt"][()],
            "ledger": f["ledger"][()],
            "traces": {int(k): f["traces"][k][()] for k in f["traces"]},
            "snapshots": len(f["snapshots"]),
        }
    return out
