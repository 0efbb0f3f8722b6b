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

Every dataset that grows with the particles or the steps (all of the above; the
attributes stay as they are) is chunked by whole rows (at most :data:`CHUNK_BYTES` a
chunk) and compressed with gzip (:data:`COMPRESSION`: level 4 after the byte shuffle
filter, lossless), which every HDF5 reader (h5py, h5dump, ParaView) decodes without a
plugin; an empty dataset is written contiguous (there is nothing to compress).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import h5py
import numpy as np

from .provenance import provenance
from .run import RunResult
from .scene import scene_from_toml

RUN_FORMAT = "solver-run-1"
SWEEP_FORMAT = "sweep-1"

#: bytes of one chunk at most, in whole rows: big enough for gzip to work on and for a
#: full read to touch few chunks, small enough that reading part of a large snapshot
#: decompresses little beyond it
CHUNK_BYTES = 2**20
#: gzip (deflate) is built into every HDF5 library, unlike lzf; the shuffle filter groups
#: the bytes of equal significance first, which is what makes float64 arrays compress
COMPRESSION: dict = {"compression": "gzip", "compression_opts": 4, "shuffle": True}


def put_array(group: h5py.Group, name: str, data) -> h5py.Dataset:
    """Write ``data`` (an array of any shape, (rows, ...)) as dataset ``name`` of
    ``group``, chunked by whole rows and compressed (:data:`COMPRESSION`); empty or
    scalar data is written contiguous."""
    data = np.asarray(data)
    if data.ndim == 0 or data.size == 0:
        return group.create_dataset(name, data=data)
    row_bytes = max(data.itemsize * int(np.prod(data.shape[1:])), 1)
    rows = max(1, min(data.shape[0], CHUNK_BYTES // row_bytes))
    return group.create_dataset(name, data=data, chunks=(rows, *data.shape[1:]), **COMPRESSION)


def file_kind(path: str | Path) -> str:
    """What an existing file is: ``"run"`` (a solver run file), ``"sweep"`` (a sweep's
    results file), ``"in use"`` (HDF5 held open for writing by another process),
    ``"hdf5"`` (another or a damaged HDF5 file), ``"directory"``, ``"missing"``, ``"other"``."""
    path = Path(path)
    if path.is_dir():
        return "directory"
    if not path.exists():
        return "missing"
    try:
        if not h5py.is_hdf5(path):
            return "other"
    except OSError:
        return "other"
    try:
        with h5py.File(path, "r") as f:
            fmt = f.attrs.get("format")
    except BlockingIOError:
        return "in use"
    except OSError as exc:
        return "in use" if "unable to lock file" in str(exc) else "hdf5"
    if isinstance(fmt, bytes):
        fmt = fmt.decode(errors="replace")
    return {RUN_FORMAT: "run", SWEEP_FORMAT: "sweep"}.get(fmt, "hdf5")


_KIND_TEXT = {"run": "a solver run file", "hdf5": "an HDF5 file", "other": "a file"}


def output_problem(path: str | Path, force: bool = False, inputs: tuple = ()) -> str | None:
    """Why ``path`` must not be written as a run file (one line), or None.

    Refused always: a directory, a missing or unwritable folder, one of the ``inputs``
    (the scene file itself), a sweep's results file, a file locked by a sweep (its
    ``.lock``) or held open for writing; refused unless ``force``: any other existing file.
    """
    path = Path(path)
    shown = f"--out '{path}'"
    if path.is_dir():
        return f"{shown} is a directory; allowed: a file name"
    folder = path.resolve().parent
    if not folder.is_dir():
        return f"{shown}: folder {folder} does not exist"
    if not os.access(folder, os.W_OK):
        return f"{shown}: folder {folder} is not writable"
    for source in inputs:
        try:
            if path.exists() and Path(source).exists() and path.samefile(source):
                return f"{shown} is the scene file itself; allowed: another file name"
        except OSError:
            continue
    lock = Path(str(path) + ".lock")
    if lock.exists():
        return (
            f"{shown} is locked by a sweep ({lock} exists); it is never replaced; allowed: another file name"
        )
    kind = file_kind(path)
    if kind == "missing":
        return None
    if kind == "sweep":
        return f"{shown} is a sweep's results file; it is never replaced; allowed: another file name"
    if kind == "in use":
        return f"{shown} is open for writing by another process; allowed: another file name"
    if not force:
        return (
            f"{shown} exists ({_KIND_TEXT.get(kind, 'a file')}); allowed: a new file name, or --force to "
            f"replace it"
        )
    return None


def write_result(result: RunResult, path: str | Path) -> Path:
    """Write a run to ``path`` (written to a temporary name, then renamed)."""
    path = Path(path)
    tmp = path.with_name(f"{path.name}.part-{os.getpid()}")
    try:
        _write(result, tmp)
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def _write(result: RunResult, tmp: Path) -> None:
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
        put_array(final, "positions", result.positions)
        put_array(final, "velocities", result.velocities)
        put_array(final, "radii", result.radii)
        put_array(final, "masses", result.masses)
        put_array(final, "ids", result.ids)
        put_array(final, "removed_ids", result.removed_ids)
        put_array(f.create_group("steps"), "dt", result.dt_series)
        ledger = put_array(f, "ledger", np.asarray(result.ledger["rows"], float))
        ledger.attrs["columns"] = json.dumps(result.ledger["columns"])
        traces = f.create_group("traces")
        for pid, rows in result.traces.items():
            put_array(traces, str(pid), np.asarray(rows, float))
        snaps = f.create_group("snapshots")
        for k, (t, ids, pos, vel) in enumerate(result.snapshots):
            g = snaps.create_group(f"{k:06d}")
            g.attrs["t"] = t
            put_array(g, "ids", ids)
            put_array(g, "positions", pos)
            put_array(g, "velocities", vel)


def read_result(path: str | Path) -> dict:
    """Read a run file back: scene (a :class:`Scene`), summary, arrays, provenance.

    Anything that is not a complete run file (a directory, text, a foreign, truncated or
    damaged HDF5 file) raises ``ValueError`` with one line naming the file."""
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"'{path}' is a directory, not a solver run file")
    if not path.exists():
        raise ValueError(f"'{path}': no such file")
    try:
        return _read(path)
    except ValueError:
        raise
    except (OSError, KeyError, TypeError, json.JSONDecodeError) as exc:
        why = " ".join(str(exc).split()) or type(exc).__name__
        raise ValueError(
            f"'{path}' is not a readable solver run file ({type(exc).__name__}: {why[:200]})"
        ) from None


def _read(path: Path) -> dict:
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        kind = (
            "held open for writing by another process"
            if "unable to lock file" in str(exc)
            else (
                "an HDF5 file that cannot be opened (truncated or damaged)"
                if h5py.is_hdf5(path)
                else "not HDF5"
            )
        )
        raise ValueError(f"'{path}' is not a solver run file ({kind})") from None
    with f:
        if f.attrs.get("format") != RUN_FORMAT:
            fmt = f.attrs.get("format")
            what = "a sweep's results file" if fmt == SWEEP_FORMAT else "no format 'solver-run-1'"
            raise ValueError(f"'{path}' is not a solver run file ({what})")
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
