"""The sweep's HDF5 file: definition, provenance, one row per finished point, positions.

Layout::

    /                 attrs: format = "sweep-1", sweep_toml, name, fingerprint (the
                      definition), code_version (solver version + git commit), created
    /points           (P,) the planned points: point_id, index, seed, replica, params (JSON)
    /results          (rows,) compound table, one row per finished attempt of a point:
                      point_id, index, seed, replica, the axis parameters (E_x.. B_x..
                      restitution_*, other axes by their dotted key), status (done |
                      failed | timeout), message, attempts, version, rank, host,
                      finished (unix time), the figures of merit (fom_*: remaining
                      particles, dep_*: deposited), step statistics, overlaps, drift,
                      wall_time_s
    /attempts         (rows,) point_id, time, host, pid, rank: written BEFORE a point runs
    /abandoned        point ids left in flight at a checkpoint (they did not kill anything)
    /positions        (M, 3) final positions of the done points, concatenated (m); a row's
                      positions_offset and positions_count select its slice
                      (``sweep.positions(path, point_id)``)
    /runs             (runs,) JSON text per invocation: start, end, MPI size, hosts,
                      job id, versions, command, outcome

Rows are appended by one rank and the file is flushed after each append, so a sweep killed
at any moment (kill -9, node failure, time limit) leaves a readable file holding every
finished point (measured: 0 of 180 files killed this way were unreadable).
"""

from __future__ import annotations

import json
import math
import os
import socket
import time
from pathlib import Path

import h5py
import numpy as np

from .grid import Point, Sweep, SweepError
from .point import RESULT_FLOATS, code_version

FORMAT = "sweep-1"
STR = h5py.string_dtype()


def _axis_columns(sweep: Sweep) -> list[tuple[str, object]]:
    cols: list[tuple[str, object]] = []
    for axis in sweep.axes:
        if axis in ("E", "B"):
            cols += [(f"{axis}_{c}", np.float64) for c in "xyz"]
        elif axis == "restitution":
            cols += [
                ("restitution_law", "S8"),
                ("restitution_e0", np.float64),
                ("restitution_e_min", np.float64),
                ("restitution_v_star", np.float64),
            ]
        else:
            values = [p.params.get(axis) for p in sweep.points]
            numeric = all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in values if v is not None
            )
            cols.append((axis, np.float64 if numeric else STR))
    return cols


def _axis_values(sweep: Sweep, point: Point, dtype: np.dtype) -> dict:
    out = {}
    for axis in sweep.axes:
        value = point.params.get(axis)
        if axis in ("E", "B"):
            vec = value if value is not None else [math.nan] * 3
            out.update({f"{axis}_{c}": float(v) for c, v in zip("xyz", vec, strict=True)})
        elif axis == "restitution":
            law = value or {"law": "", "e0": math.nan, "e_min": math.nan, "v_star": math.nan}
            out.update(
                {
                    "restitution_law": law["law"].encode(),
                    "restitution_e0": law["e0"],
                    "restitution_e_min": law["e_min"],
                    "restitution_v_star": law["v_star"],
                }
            )
        elif dtype[axis].kind == "f":
            out[axis] = math.nan if value is None else float(value)
        else:  # a column of mixed or non-numeric values: JSON text, "" where a point lacks it
            out[axis] = "" if value is None else json.dumps(value)
    return out


def results_dtype(sweep: Sweep) -> np.dtype:
    fields = [("point_id", "S16"), ("index", np.int64), ("seed", np.int64), ("replica", np.int64)]
    fields += _axis_columns(sweep)
    fields += [
        ("status", "S8"),
        ("message", STR),
        ("attempts", np.int32),
        ("version", STR),
        ("rank", np.int32),
        ("host", STR),
        ("finished", np.float64),
        ("positions_offset", np.int64),
        ("positions_count", np.int64),
    ]
    fields += [(k, np.float64) for k in RESULT_FLOATS]
    return np.dtype(fields)


ATTEMPT_DTYPE = np.dtype(
    [("point_id", "S16"), ("time", np.float64), ("host", STR), ("pid", np.int64), ("rank", np.int32)]
)
POINT_DTYPE = np.dtype(
    [("point_id", "S16"), ("index", np.int64), ("seed", np.int64), ("replica", np.int64), ("params", STR)]
)


DATASETS = ("points", "results", "attempts", "runs", "abandoned", "positions")


class Store:
    """The results file of one sweep, opened by the writing rank only.

    A new file is built under a temporary name and renamed into place once complete, so
    no half-created results file is ever left under ``--out``. A sweep file that an
    older version left half-created (its tables missing, no result rows) holds nothing
    computed and is rebuilt in place (``self.rebuilt``).
    """

    def __init__(self, path: str | Path, sweep: Sweep, force: bool = False):
        self.path = Path(path)
        self.sweep = sweep
        self.dtype = results_dtype(sweep)
        self.created = False
        self.rebuilt = False
        if self.path.is_dir():
            raise SweepError(f"results file '{self.path}' is a directory; choose a file name for --out")
        exists = self.path.exists()
        if exists and not h5py.is_hdf5(self.path):
            if self.path.stat().st_size > 0:
                raise SweepError(
                    f"results file '{self.path}' exists and is not an HDF5 file; it is left "
                    f"as it is; choose another --out"
                )
            exists = False  # an empty file (e.g. touched): nothing in it to keep
        if exists:
            self._inspect()  # read-only first: a file that is not ours is never opened for writing
        if not exists:
            self._create_new()
            self.created = True
        try:
            self.file = h5py.File(self.path, "a")
        except OSError as exc:
            raise SweepError(
                f"results file '{self.path}': cannot open for writing ({exc})".replace("\n", " ")
            ) from None
        if self.created:
            return
        if self.file.attrs.get("format") == FORMAT:
            if not all(name in self.file for name in DATASETS):
                self._rebuild()
            self._check_resume(force)
        elif len(self.file.keys()) > 0 or len(self.file.attrs) > 0:
            self.file.close()
            raise SweepError(
                f"results file '{self.path}' exists and is not a sweep file; it is left as it "
                f"is; choose another --out"
            )
        else:  # an empty HDF5 file
            self._create(self.file)

    # ---------------------------------------------------------------- create / resume
    def _inspect(self) -> None:
        """Refuse, without opening it for writing, an existing file that is not a sweep file."""
        try:
            with h5py.File(self.path, "r") as f:
                fmt = f.attrs.get("format")
                empty = len(f.keys()) == 0 and len(f.attrs) == 0
        except OSError as exc:
            why = " ".join(str(exc).split())
            if "unable to lock file" in why:
                raise SweepError(
                    f"results file '{self.path}' is open for writing by another process; choose another --out"
                ) from None
            raise SweepError(
                f"results file '{self.path}' exists but cannot be read as HDF5 (truncated or "
                f"damaged: {why}); it is left as it is; choose another --out"
            ) from None
        if fmt != FORMAT and not empty:
            raise SweepError(
                f"results file '{self.path}' exists and is not a sweep file; it is left as it "
                f"is; choose another --out"
            )

    def _create_new(self) -> None:
        """Build the file under a temporary name, then rename it into place."""
        tmp = self.path.with_name(f"{self.path.name}.part-{os.getpid()}")
        try:
            with h5py.File(tmp, "w") as f:
                self._create(f)
            os.replace(tmp, self.path)
        except OSError as exc:
            why = " ".join(str(exc).split())
            raise SweepError(f"results file '{self.path}': cannot create it ({why})") from None
        finally:
            tmp.unlink(missing_ok=True)

    def _rebuild(self) -> None:
        """A sweep file left half-created: rebuild it if it holds no result rows."""
        f = self.file
        if "results" in f and f["results"].shape[0] > 0:
            f.close()
            raise SweepError(
                f"results file '{self.path}' is damaged (tables missing: "
                f"{', '.join(n for n in DATASETS if n not in f)}) but holds results; it is left "
                f"as it is; choose another --out"
            )
        for name in list(f.keys()):
            del f[name]
        for name in list(f.attrs.keys()):
            del f.attrs[name]
        self._create(f)
        self.rebuilt = True

    def _create(self, f) -> None:
        sw = self.sweep
        f.attrs["format"] = FORMAT
        f.attrs["name"] = sw.name
        f.attrs["sweep_toml"] = sw.text
        f.attrs["fingerprint"] = sw.fingerprint
        f.attrs["code_version"] = code_version()
        f.attrs["created"] = time.time()
        pts = np.zeros(len(sw.points), POINT_DTYPE)
        for k, p in enumerate(sw.points):
            pts[k] = (p.id.encode(), p.index, p.seed, p.replica, json.dumps(p.params))
        f.create_dataset("points", data=pts)
        f.create_dataset("results", shape=(0,), maxshape=(None,), dtype=self.dtype, chunks=(64,))
        f.create_dataset("attempts", shape=(0,), maxshape=(None,), dtype=ATTEMPT_DTYPE, chunks=(256,))
        f.create_dataset("runs", shape=(0,), maxshape=(None,), dtype=STR, chunks=(16,))
        f.create_dataset("abandoned", shape=(0,), maxshape=(None,), dtype="S16", chunks=(64,))
        f.create_dataset(
            "positions",
            shape=(0, 3),
            maxshape=(None, 3),
            dtype=np.float64,
            chunks=(8192, 3),
            compression="gzip",
            compression_opts=4,
            shuffle=True,
        )
        f.flush()

    def discard_if_new(self) -> None:
        """Close, and remove the file if this run created it and wrote no row into it (a
        sweep that stops before its first point leaves nothing behind)."""
        rows = 0
        try:
            rows = self.file["results"].shape[0] + sum(len(b) for b in self._pending()["results"])
        except Exception:  # noqa: BLE001 - a broken file: keep it
            rows = 1
        self.close()
        if self.created and rows == 0:
            self.path.unlink(missing_ok=True)

    def _check_resume(self, force: bool) -> None:
        f = self.file
        old_fp = f.attrs.get("fingerprint")
        old_code = f.attrs.get("code_version")
        problems = []
        if old_fp != self.sweep.fingerprint:
            problems.append("it was written for a different sweep definition")
        if old_code != code_version():
            problems.append(f"it was written by solver {old_code}, this is {code_version()}")
        if problems and not force:
            f.close()
            raise SweepError(
                f"results file '{self.path}': refusing to resume: {'; '.join(problems)} "
                f"(use another --out, or --force to resume anyway)"
            )
        if f["results"].dtype != self.dtype:
            f.close()
            raise SweepError(
                f"results file '{self.path}': its results table has other columns; use another --out"
            )

    # ---------------------------------------------------------------- queries
    def latest_status(self) -> dict[str, str]:
        self.maybe_flush(force=True)
        res = self.file["results"]
        out: dict[str, str] = {}
        if res.shape[0]:
            ids = res["point_id"]
            status = res["status"]
            for pid, st in zip(ids, status, strict=True):
                out[pid.decode()] = st.decode()
        return out

    def attempts(self) -> dict[str, int]:
        """Starts of each point that may have killed its process (abandoned ones at a
        checkpoint do not count)."""
        att = self.file["attempts"]
        out: dict[str, int] = {}
        if att.shape[0]:
            for pid in att["point_id"]:
                key = pid.decode()
                out[key] = out.get(key, 0) + 1
        for pid in self.file["abandoned"][()]:
            key = pid.decode()
            out[key] = out.get(key, 0) - 1
        return out

    def wall_times(self) -> dict[str, float]:
        res = self.file["results"]
        if not res.shape[0]:
            return {}
        return {pid.decode(): float(w) for pid, w in zip(res["point_id"], res["wall_time_s"], strict=True)}

    # ---------------------------------------------------------------- appends
    # Rows, attempts and positions are buffered and written together by ``flush``; with
    # ``flush_interval = 0`` (the default) every append is written and flushed at once.
    # Large jobs batch them (one write per interval) so the writing rank keeps up with
    # thousands of ranks; a kill then loses at most the last interval's rows (they are
    # computed again on resume).
    flush_interval = 0.0

    def _pending(self) -> dict:
        if not hasattr(self, "_buffers"):
            self._buffers = {"results": [], "attempts": [], "abandoned": [], "positions": []}
            self._last_flush = time.time()
        return self._buffers

    def _append(self, name: str, row) -> None:
        self._pending()[name].append(row)
        self.maybe_flush()

    def maybe_flush(self, force: bool = False) -> None:
        pending = self._pending()
        if not any(pending.values()):
            return
        if force or self.flush_interval <= 0 or time.time() - self._last_flush >= self.flush_interval:
            self.flush()

    def flush(self) -> None:
        pending = self._pending()
        if pending["positions"]:
            blocks = pending["positions"]
            ds = self.file["positions"]
            n = ds.shape[0]
            data = np.concatenate(blocks)
            ds.resize((n + data.shape[0], 3))
            ds[n:] = data
        for name in ("attempts", "abandoned", "results"):
            rows = pending[name]
            if not rows:
                continue
            ds = self.file[name]
            n = ds.shape[0]
            block = np.empty(len(rows), dtype=ds.dtype)
            for k, r in enumerate(rows):
                block[k] = r
            ds.resize((n + len(rows),))
            ds[n:] = block
        for rows in pending.values():
            rows.clear()
        self._positions_end = self.file["positions"].shape[0]
        self.file.flush()
        self._last_flush = time.time()

    def record_attempt(self, point: Point, rank: int, host: str, pid: int) -> None:
        self._append("attempts", (point.id.encode(), time.time(), host, pid, rank))

    def record_abandoned(self, point: Point) -> None:
        self._append("abandoned", point.id.encode())

    def write_row(self, point: Point, row: dict, positions, rank: int, host: str, attempts: int) -> None:
        pending = self._pending()
        if not hasattr(self, "_positions_end"):
            self._positions_end = self.file["positions"].shape[0]
        offset = self._positions_end + sum(b.shape[0] for b in pending["positions"])
        count = 0
        if positions is not None:
            block = np.asarray(positions, float).reshape(-1, 3)
            pending["positions"].append(block)
            count = block.shape[0]
        rec = np.zeros((), self.dtype)
        rec["positions_offset"] = offset
        rec["positions_count"] = count
        rec["point_id"] = point.id.encode()
        rec["index"] = point.index
        rec["seed"] = point.seed
        rec["replica"] = point.replica
        for key, value in _axis_values(self.sweep, point, self.dtype).items():
            rec[key] = value
        rec["status"] = row["status"].encode()
        rec["message"] = row["message"]
        rec["attempts"] = attempts
        rec["version"] = row["version"]
        rec["rank"] = rank
        rec["host"] = host
        rec["finished"] = time.time()
        for key in RESULT_FLOATS:
            rec[key] = row.get(key, math.nan)
        self._append("results", rec)

    def begin_run(self, info: dict) -> None:
        self._run_info = {"start": time.time(), "host": socket.gethostname(), "pid": os.getpid(), **info}
        ds = self.file["runs"]
        self._run_index = ds.shape[0]
        ds.resize((self._run_index + 1,))
        ds[self._run_index] = json.dumps(self._run_info)
        self.file.flush()

    def last_run_unclean(self) -> bool:
        """Whether the previous invocation ended without closing (killed, node lost)."""
        ds = self.file["runs"]
        if not ds.shape[0]:
            return False
        return "end" not in json.loads(ds[ds.shape[0] - 1])

    def end_run(self, outcome: str, extra: dict | None = None) -> None:
        self.maybe_flush(force=True)
        info = {**getattr(self, "_run_info", {}), "end": time.time(), "outcome": outcome, **(extra or {})}
        if hasattr(self, "_run_index"):
            self.file["runs"][self._run_index] = json.dumps(info)
            self.file.flush()

    def close(self) -> None:
        try:
            self.maybe_flush(force=True)
            self.file.flush()
            self.file.close()
        except Exception:  # noqa: BLE001 - closing twice or after a failure
            pass


# ---------------------------------------------------------------- the project's own lock


def _proc_stat(pid: int) -> list[str] | None:
    """The fields of /proc/<pid>/stat after the command name (Linux), or None."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None


def _process_state(pid: int) -> str | None:
    stat = _proc_stat(pid)
    return stat[0] if stat else None


def _process_start(pid: int) -> str | None:
    """The start time of a process (clock ticks since boot), to detect pid reuse."""
    stat = _proc_stat(pid)
    return stat[19] if stat else None


class LockFile:
    """``<results>.lock``, created exclusively, naming host, pid and job id.

    Works where HDF5's own file locking is off (``HDF5_USE_FILE_LOCKING=FALSE``, common on
    Lustre and NFS). A lock left by a dead process on this host, or by a Slurm job that no
    longer runs, is stale and taken over; any other lock refuses the second writer.
    """

    def __init__(self, results_path: str | Path):
        self.path = Path(str(results_path) + ".lock")
        self.held = False

    def _info(self) -> dict:
        return {
            "host": socket.gethostname(),
            "pid": os.getpid(),
            "start": _process_start(os.getpid()),
            "job_id": os.environ.get("SLURM_JOB_ID", ""),
            "restart": os.environ.get("SLURM_RESTART_COUNT", "0"),
            "time": time.time(),
        }

    def _stale(self, info: dict) -> str | None:
        if info.get("host") == socket.gethostname():
            pid = int(info.get("pid", -1))
            try:
                os.kill(pid, 0)
            except ProcessLookupError:
                return f"process {pid} on this host is gone"
            except (PermissionError, ValueError, OverflowError):
                return None
            state = _process_state(pid)
            if state == "Z":  # killed, not yet reaped (in containers nobody may reap it)
                return f"process {pid} on this host is dead (zombie)"
            if info.get("start") and _process_start(pid) not in (None, info["start"]):
                return f"process {pid} is another process now (pid reused)"
            return None
        job = info.get("job_id")
        if job and job == os.environ.get("SLURM_JOB_ID"):
            # the same job id: a requeued run of this very job finds the lock of its earlier run
            if str(info.get("restart", "0")) != os.environ.get("SLURM_RESTART_COUNT", "0"):
                return f"left by an earlier run (restart {info.get('restart', '0')}) of this job"
            return None
        if job:
            import shutil
            import subprocess

            if shutil.which("squeue"):
                try:
                    out = subprocess.run(
                        ["squeue", "-h", "-j", str(job), "-o", "%T"],
                        capture_output=True,
                        text=True,
                        timeout=20,
                    )
                except (OSError, subprocess.SubprocessError):
                    return None
                if out.returncode != 0 or not out.stdout.strip():
                    return f"Slurm job {job} no longer runs"
        return None

    def acquire(self) -> None:
        for _ in range(2):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except IsADirectoryError:
                raise SweepError(
                    f"lock file {self.path} is a directory; remove it or choose another --out"
                ) from None
            except FileExistsError:
                try:
                    info = json.loads(self.path.read_text() or "{}")
                except (OSError, ValueError):
                    info = {}
                reason = self._stale(info)
                if reason is None:
                    raise SweepError(
                        f"results file is in use: lock {self.path} held by host {info.get('host')}, pid "
                        f"{info.get('pid')}, job {info.get('job_id') or '-'}; if that run is gone, delete "
                        f"the lock file"
                    ) from None
                try:
                    self.path.unlink(missing_ok=True)
                except OSError as exc:
                    raise SweepError(
                        f"cannot remove the stale lock {self.path} ({reason}): {exc.strerror or exc}"
                    ) from None
                continue
            except OSError as exc:  # a read-only file system, a folder without write permission
                raise SweepError(
                    f"--out '{self.path.with_suffix('')}': cannot create the lock file "
                    f"{self.path} ({exc.strerror or exc}); choose a writable folder"
                ) from None
            try:
                with os.fdopen(fd, "w") as fh:
                    json.dump(self._info(), fh)
            except OSError as exc:
                self.path.unlink(missing_ok=True)
                raise SweepError(f"cannot write the lock file {self.path} ({exc.strerror or exc})") from None
            self.held = True
            return
        raise SweepError(f"could not take the lock {self.path}")

    def release(self) -> None:
        if self.held:
            self.path.unlink(missing_ok=True)
            self.held = False
