"""``python -m sweep submit``: render a Slurm batch script for a sweep and ``sbatch`` it.

The templates are ``slurm/sweep.sbatch`` (one MPI job over one or more nodes) and
``slurm/sweep-requeue.sbatch`` (``--requeue``: checkpoint before the time limit on
SIGUSR1 and requeue until the sweep is complete). Every value is validated first (the
sweep file itself with :func:`sweep.grid.load_sweep` and its base scene's packing, the
time limit, positive counts, partition and account names of Slurm's characters, no control
characters anywhere) and then quoted: ``#SBATCH`` values in double quotes with ``\\`` and
``"`` escaped (how sbatch reads those lines; ``%`` doubled in file names), shell values with
:func:`shlex.quote`.
So a job name like ``x; rm -rf /`` or a path with spaces and quotes cannot break the script
or inject into it.

Next to the results file ``R`` the job writes its log ``R.slurm-<jobid>.log`` and the
submitted script is kept as ``R.sbatch`` (``sbatch R.sbatch`` resumes a checkpointed sweep).

``python -m sweep.submit state R [--since T]`` is the batch scripts' helper: it prints
``RESULTS DONE TOTAL OUTCOME`` (points with a result of any status, points done, points
planned, outcome of the latest run if it started at or after unix time T: ``none`` if
not, ``unclean`` if it never ended, else the sweep's own: completed, checkpointed).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shlex
import shutil
import stat
import subprocess
import sys
import time
import unicodedata
from dataclasses import dataclass
from pathlib import Path

from .grid import Sweep, SweepError, check_base_scene, load_sweep

TEMPLATES = Path(__file__).resolve().parents[1] / "slurm"
PLAIN_TEMPLATE = "sweep.sbatch"
REQUEUE_TEMPLATE = "sweep-requeue.sbatch"

#: Slurm partition names (a comma-separated list is allowed) and account names
NAME_RE = re.compile(r"^[A-Za-z0-9_.\-]+$")
TIME_RE = re.compile(r"^(?:(?P<d>\d{1,3})-)?(?P<h>\d{1,4}):(?P<m>\d{2}):(?P<s>\d{2})$")
MAX_COUNT = 100_000
MAX_TEXT = 512
#: the shortest time limit that leaves room to checkpoint and requeue (Slurm's granularity is a minute)
MIN_REQUEUE_LIMIT = 120
#: grace of the plain template (the script lowers it below Slurm's KillWait at run time)
PLAIN_GRACE = 60
MAX_REQUEUES = 20


@dataclass(frozen=True)
class Job:
    """A rendered batch script and where its files go."""

    script: str
    script_path: Path
    log_pattern: str
    out: Path
    sweep: Sweep


# ---------------------------------------------------------------- validation


def _check_text(what: str, value: str) -> str:
    """Refuse control characters (newlines above all): they would end an #SBATCH line."""
    if not isinstance(value, str) or value == "":
        raise SweepError(f"{what}: must be a non-empty text")
    if len(value) > MAX_TEXT:
        raise SweepError(f"{what}: longer than {MAX_TEXT} characters")
    for ch in value:
        if unicodedata.category(ch) in ("Cc", "Cf", "Cs", "Co", "Cn", "Zl", "Zp"):
            raise SweepError(f"{what} {value!r}: control characters (newline, tab, ...) are not allowed")
    return value


def parse_time(text: str) -> int:
    """Slurm time limit ``HH:MM:SS`` or ``D-HH:MM:SS`` -> seconds (> 0)."""
    text = _check_text("--time", text)
    m = TIME_RE.match(text)
    if not m:
        raise SweepError(f"--time {text!r}: allowed: HH:MM:SS or D-HH:MM:SS (e.g. 01:30:00, 2-00:00:00)")
    days, hours = int(m["d"] or 0), int(m["h"])
    minutes, seconds = int(m["m"]), int(m["s"])
    if minutes >= 60 or seconds >= 60 or (m["d"] is not None and hours >= 24):
        raise SweepError(f"--time {text!r}: minutes and seconds must be below 60 (hours below 24 with days)")
    total = ((days * 24 + hours) * 60 + minutes) * 60 + seconds
    if total <= 0:
        raise SweepError(f"--time {text!r}: must be longer than zero")
    return total


def _positive(what: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= MAX_COUNT:
        raise SweepError(f"{what} {value!r}: allowed: an integer from 1 to {MAX_COUNT}")
    return value


def _slurm_name(what: str, value: str | None, allow_list: bool = False) -> str | None:
    if value is None:
        return None
    value = _check_text(what, value)
    parts = value.split(",") if allow_list else [value]
    if not all(NAME_RE.match(p) for p in parts):
        allowed = "letters, digits, '_', '.', '-'" + (" (a comma-separated list)" if allow_list else "")
        raise SweepError(f"{what} {value!r}: allowed: {allowed}")
    return value


def checkpoint_timing(limit_s: int, point_wall_time: float = 0.0) -> tuple[int, int]:
    """(grace, signal lead) in seconds for a requeued sweep with this time limit.

    In-flight points get the grace after the warning: a point's own wall budget (plus a
    margin) where the sweep sets one, else an eighth of the time limit, at least 15 s and at
    most 300 s or a quarter of the limit. The warning comes 30 s more before the limit (to
    flush, exit and requeue); Slurm may send it up to ~60 s earlier still, never later.
    """
    grace = point_wall_time + 15 if point_wall_time > 0 else limit_s / 8
    grace = int(max(15, min(grace, 300, limit_s / 4)))
    return grace, grace + 30


def _sbatch_quote(value: str, filename: bool = False) -> str:
    """A value for an ``#SBATCH --opt=VALUE`` line: sbatch groups "..." and unescapes \\x.

    In file names ``%`` starts a replacement (``%j``) and is doubled.
    """
    if filename:
        value = value.replace("%", "%%")
    return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _python(args) -> str:
    exe = getattr(args, "python", None) or sys.executable
    _check_text("--python", exe)
    path = os.path.abspath(exe)
    if not (os.path.isfile(path) and os.access(path, os.X_OK)):
        raise SweepError(f"python interpreter '{exe}': not an executable file")
    return path


def _check_results(out: Path, sweep: Sweep) -> None:
    if not out.parent.is_dir():
        raise SweepError(f"--out '{out}': its folder does not exist")
    if out.is_dir():
        raise SweepError(f"--out '{out}': is a folder; name the results file (HDF5)")
    if not out.exists():
        return
    import h5py

    from .store import FORMAT

    try:
        with h5py.File(out, "r", locking=False) as f:
            fmt, fingerprint = f.attrs.get("format"), f.attrs.get("fingerprint")
    except OSError as exc:
        raise SweepError(
            f"--out '{out}': exists and is not a readable HDF5 file ({' '.join(str(exc).split())})"
        ) from None
    if fmt != FORMAT:
        raise SweepError(f"--out '{out}': exists and is not a sweep results file; choose another --out")
    if fingerprint != sweep.fingerprint:
        raise SweepError(
            f"--out '{out}': was written for a different sweep definition; choose another --out "
            f"(or resume it by hand with python -m sweep run --force)"
        )


# ---------------------------------------------------------------- rendering


def _fill(template: str, values: dict[str, str]) -> str:
    def repl(m: re.Match) -> str:
        return values[m.group(1)]

    text = re.sub(r"\{\{([A-Z_]+)\}\}", repl, template)
    return "\n".join(line for line in text.split("\n") if line != "\0")  # drop emptied option lines


def render(args) -> Job:
    """Validate the arguments and the sweep file; the batch script (nothing is submitted)."""
    sweep_path = os.path.abspath(_check_text("sweep file", args.sweep))
    sweep = load_sweep(sweep_path)
    check_base_scene(sweep)
    out = Path(os.path.abspath(_check_text("--out", args.out)))
    if "\\" in str(out):
        raise SweepError(f"--out '{out}': a backslash would turn off Slurm's %j in the log file name")
    _check_results(out, sweep)
    nodes = _positive("--nodes", args.nodes)
    tasks = _positive("--ntasks-per-node", args.ntasks_per_node)
    limit = parse_time(args.time)
    partition = _slurm_name("--partition", args.partition, allow_list=True)
    account = _slurm_name("--account", args.account)
    job_name = args.job_name if args.job_name is not None else f"sweep-{sweep.name}"
    job_name = _check_text("--job-name", job_name)
    python = _python(args)
    requeue = bool(args.requeue)
    if requeue and limit < MIN_REQUEUE_LIMIT:
        raise SweepError(
            f"--time {args.time}: with --requeue at least 00:02:00 (the warning signal must "
            f"leave time to checkpoint; Slurm may send it up to 60 s early)"
        )
    if requeue:
        grace, lead = checkpoint_timing(limit, sweep.point_wall_time)
    else:
        grace, lead = PLAIN_GRACE, 0
    script_path = Path(str(out) + ".sbatch")
    log_pattern = _sbatch_quote(str(out) + ".slurm-", filename=True)[:-1] + '%j.log"'
    optional = []
    if partition:
        optional.append(f"#SBATCH --partition={_sbatch_quote(partition)}")
    if account:
        optional.append(f"#SBATCH --account={_sbatch_quote(account)}")
    values = {
        "JOB_NAME": _sbatch_quote(job_name),
        "NODES": str(nodes),
        "NTASKS_PER_NODE": str(tasks),
        "TIME": _sbatch_quote(args.time),
        "LOG": log_pattern,
        "OPTIONAL_SBATCH": "\n".join(optional) if optional else "\0",
        "PYTHON": shlex.quote(python),
        "SWEEP": shlex.quote(sweep_path),
        "OUT": shlex.quote(str(out)),
        "SCRIPT": shlex.quote(str(script_path)),
        "GRACE": str(grace),
        "SIGNAL_LEAD": str(lead),
        "MAX_REQUEUES": str(MAX_REQUEUES),
    }
    name = REQUEUE_TEMPLATE if requeue else PLAIN_TEMPLATE
    try:
        template = (TEMPLATES / name).read_text()
    except OSError:
        raise SweepError(
            f"batch template {TEMPLATES / name} not found (submit needs the project's "
            f"slurm/ folder: an editable install or a checkout)"
        ) from None
    script = _fill(template, values)
    return Job(
        script=script, script_path=script_path, log_pattern=str(out) + ".slurm-%j.log", out=out, sweep=sweep
    )


def submit(args) -> int:
    """Render, then print (``--dry-run``) or ``sbatch`` the script and print the job id.

    Exit status: 0 submitted (or printed), 2 bad input or sbatch refused (one line on stderr).
    """
    try:
        job = render(args)
    except SweepError as exc:
        print("error: " + " ".join(str(exc).split()), file=sys.stderr)
        return 2
    if args.dry_run:
        sys.stdout.write(job.script)
        return 0
    sbatch = shutil.which("sbatch")
    if sbatch is None:
        print(
            "error: sbatch not found (is Slurm installed here?); --dry-run prints the script", file=sys.stderr
        )
        return 2
    job.script_path.write_text(job.script)
    try:
        proc = subprocess.run(
            [sbatch, "--parsable", str(job.script_path)],
            capture_output=True,
            text=True,
            cwd=job.out.parent,
            timeout=120,
        )
    except (OSError, subprocess.SubprocessError) as exc:
        print(f"error: sbatch failed: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    if proc.returncode != 0:
        print(
            f"error: sbatch refused the job: {' '.join(proc.stderr.split()) or proc.returncode}",
            file=sys.stderr,
        )
        return 2
    job_id = proc.stdout.strip().split(";")[0]
    print(job_id)
    print(
        f"sweep: submitted job {job_id}: {len(job.sweep.points)} points -> {job.out}; "
        f"log {job.log_pattern.replace('%j', job_id)}; script {job.script_path}",
        file=sys.stderr,
    )
    return 0


# ---------------------------------------------------------------- the batch scripts' helper


def state(path: str | Path, since: float = 0.0) -> tuple[int, int, int, str]:
    """(points with a result of any status, points done, points planned, outcome of the
    latest run if it started at or after ``since``: none, unclean (never ended) or the
    sweep's own: completed, checkpointed, ranks_lost)."""
    import h5py

    path = Path(path)
    if not path.exists():
        return 0, 0, 0, "none"
    with h5py.File(path, "r", locking=False) as f:
        total = int(f["points"].shape[0]) if "points" in f else 0
        latest: dict[bytes, bytes] = {}
        if "results" in f and f["results"].shape[0]:
            table = f["results"].fields(["point_id", "status"])[()]
            pairs = zip(table["point_id"], table["status"], strict=True)
            latest = {bytes(pid): bytes(st) for pid, st in pairs}
        done = sum(st == b"done" for st in latest.values())
        outcome = "none"
        if "runs" in f:
            for raw in f["runs"][()][::-1]:
                info = json.loads(raw)
                if float(info.get("start", 0)) >= since:
                    outcome = str(info.get("outcome", "unclean")) if "end" in info else "unclean"
                break
    return len(latest), done, total, outcome.replace(" ", "_")


def stale_mpich_segments(
    folder: str | Path = "/dev/shm", uid: int | None = None, min_age: float = 0.0
) -> list[Path]:
    """MPICH shared-memory segments of this user that no process has mapped or open (and,
    with ``min_age``, unchanged for that many seconds).

    MPICH names a job's segment after its PMI name, which under srun is ``<jobid>.<step>``:
    a requeued job's new step 0 opens the segment that a killed rank of the previous run
    left behind and fails in MPI_Init ("Message from rank 1 and tag 7 truncated"). Under
    mpiexec the name carries no job or process id, hence the check of /proc/*/maps and fd
    (processes that cannot be inspected are skipped: a rank of this user can be, and one
    that mapped its segment keeps it even if the name is removed).
    """
    folder = Path(folder)
    uid = os.getuid() if uid is None else uid
    now = time.time()
    candidates = []
    for p in (*folder.glob("mpich_shm_*"), *folder.glob("mpich_vci_*")):
        try:
            st = p.lstat()
        except OSError:
            continue
        if stat.S_ISREG(st.st_mode) and st.st_uid == uid and now - st.st_mtime >= min_age:
            candidates.append(p)
    if not candidates:
        return []
    in_use: set[str] = set()
    for proc in Path("/proc").glob("[0-9]*"):
        try:
            maps = (proc / "maps").read_text()
        except OSError:
            maps = ""
        for line in maps.splitlines():
            fields = line.split(None, 5)
            if len(fields) == 6:
                in_use.add(fields[5].removesuffix(" (deleted)").strip())
        try:
            fds = list((proc / "fd").iterdir())
        except OSError:
            fds = []
        for fd in fds:
            try:
                in_use.add(os.readlink(fd))
            except OSError:
                continue
    return [p for p in candidates if str(p) not in in_use and str(p.resolve()) not in in_use]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m sweep.submit", description="helper of the Slurm batch scripts"
    )
    sub = p.add_subparsers(dest="command", required=True)
    s = sub.add_parser("state", help="print RESULTS DONE TOTAL OUTCOME of a results file")
    s.add_argument("results")
    s.add_argument("--since", type=float, default=0.0, help="only a run started at or after this unix time")
    c = sub.add_parser(
        "clean-shm", help="remove this user's MPICH shared-memory segments that no process uses"
    )
    c.add_argument("--folder", default="/dev/shm")
    args = p.parse_args(argv)
    if args.command == "clean-shm":
        for path in stale_mpich_segments(args.folder):
            try:
                path.unlink()
                print(f"removed stale MPICH segment {path}")
            except OSError as exc:
                print(f"could not remove {path}: {exc}", file=sys.stderr)
        return 0
    try:
        results, done, total, outcome = state(args.results, args.since)
    except (OSError, KeyError, ValueError) as exc:
        print(f"error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 1
    print(results, done, total, outcome)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
