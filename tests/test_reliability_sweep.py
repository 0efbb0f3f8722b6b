"""The sweep under faults, for real: ``mpiexec -n 2`` in subprocesses with timeouts.

A failure injected at every stage on either rank (``SWEEP_FAULT``) ends the whole job
with one line and a non-zero exit, never a hang; nothing computed is lost and a resume
completes. Bad input is refused before any file is created; a half-created results file
is rebuilt; failed rows carry NaN figures of merit; progress lines appear under mpiexec.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
from sweep_common import ENV, SMALL

import sweep
from sweep import mpi

MPIEXEC = shutil.which(
    "mpiexec", path=f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}"
)


def write(folder: Path, text: str = SMALL) -> Path:
    path = folder / "sweep.toml"
    path.write_text(text)
    return path


def launch(args: list[str], ranks: int = 2, timeout: int = 90, env: dict | None = None):
    """``timeout -k 5 N mpiexec -n RANKS python -m sweep ARGS`` (ranks=0: no mpiexec)."""
    cmd = ["timeout", "-k", "5", str(timeout)]
    if ranks:
        assert MPIEXEC, "mpiexec not found (install the mpich extra)"
        cmd += [MPIEXEC, "-n", str(ranks)]
    cmd += [sys.executable, "-m", "sweep", *args]
    return subprocess.run(cmd, env=env or ENV, capture_output=True, text=True, timeout=timeout + 10)


def one_error_line(stderr: str) -> str:
    assert "Traceback" not in stderr, stderr
    errors = [line for line in stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 1, stderr
    return errors[0]


def files(folder: Path) -> set[str]:
    return {p.name for p in folder.iterdir()}


# ---------------------------------------------------------------- faults at every stage


@pytest.mark.parametrize(
    "stage, rank", [(s, r) for s in ("parse", "plan", "broadcast", "warmup") for r in (0, 1)]
)
def test_fault_before_the_points_stops_every_rank_and_leaves_nothing(tmp_path, stage, rank):
    spec = write(tmp_path)
    start = time.time()
    proc = launch(
        ["run", str(spec), "--out", str(tmp_path / "f.h5"), "--quiet"],
        timeout=90,
        env={**ENV, "SWEEP_FAULT": f"{stage}:{rank}"},
    )
    assert proc.returncode == 1, proc.stderr
    line = one_error_line(proc.stderr)
    assert f"stage '{stage}' on rank {rank}" in line and "InjectedFault" in line
    assert proc.stderr.strip() == line  # nothing else on stderr either
    assert time.time() - start < 60
    assert files(tmp_path) == {"sweep.toml"}  # no results file, no lock


@pytest.mark.parametrize("stage, rank", [("point", 0), ("point", 1), ("write", 0), ("finish", 0)])
def test_fault_while_computing_stops_the_job_and_a_resume_completes(tmp_path, stage, rank):
    spec = write(tmp_path)
    out = tmp_path / "f.h5"
    proc = launch(
        ["run", str(spec), "--out", str(out), "--quiet"],
        timeout=90,
        env={**ENV, "SWEEP_FAULT": f"{stage}:{rank}"},
    )
    assert proc.returncode == 1, proc.stderr
    line = one_error_line(proc.stderr)
    assert f"stage '{stage}' on rank {rank}" in line and str(out) in line and "resume" in line
    assert not (tmp_path / "f.h5.lock").exists()
    before = sweep.load(out)  # readable, every written row kept
    again = launch(["run", str(spec), "--out", str(out), "--quiet"], timeout=120)
    assert again.returncode == 0, again.stderr
    after = sweep.load(out)
    assert len(after) == 12 and (after["status"] == "done").all()
    kept = after.set_index("point_id").loc[before["point_id"], "finished"].to_numpy()
    assert np.array_equal(kept, before["finished"].to_numpy())  # not computed again


# ---------------------------------------------------------------- refused before anything is created


def _refused(tmp_path: Path, text: str, *words: str, ranks: int = 2, extra=()) -> None:
    spec = write(tmp_path, text)
    start = time.time()
    proc = launch(["run", str(spec), "--out", str(tmp_path / "r.h5"), *extra], ranks=ranks, timeout=90)
    assert proc.returncode == 2, proc.stderr
    line = one_error_line(proc.stderr)
    assert proc.stderr.strip() == line
    for word in words:
        assert word in line, line
    assert files(tmp_path) == {"sweep.toml"}
    assert time.time() - start < 60


def test_huge_seed_is_refused_under_mpi(tmp_path):
    _refused(
        tmp_path,
        SMALL.replace("replicas = 2", "seeds = [18446744073709551616]"),
        "sweep.seeds",
        "18446744073709551616",
        "2^63 - 1",
    )


def test_a_billion_replicas_is_refused_at_once(tmp_path):
    _refused(tmp_path, SMALL.replace("replicas = 2", "replicas = 1_000_000_000"), "sweep.replicas", "100000")


def test_a_billion_particles_is_refused_before_allocating(tmp_path):
    _refused(
        tmp_path,
        SMALL.replace('"particles.count" = 40', '"particles.count" = 1_000_000_000'),
        "particles.count",
        "memory",
    )


@pytest.mark.parametrize(
    "axes, words",
    [
        ('E = [1000]\n"field.E" = [[0, 0, 0]]', ("grid.E", "grid.field.E")),
        (
            'restitution = [0.8]\n"contact.restitution" = [0.3]',
            ("grid.restitution", "grid.contact.restitution"),
        ),
    ],
)
def test_axes_that_set_the_same_key_are_refused(tmp_path, axes, words):
    grid = "E = [0, 1000, 10000]\nrestitution = [0.8, {e0 = 0.5, e_min = 0.2, v_star = 10}]"
    _refused(tmp_path, SMALL.replace(grid, axes), *words)


def test_directory_and_binary_base_are_refused_in_one_line(tmp_path):
    _refused(tmp_path, SMALL.replace('base = "cluster-impact"', 'base = "."'), "sweep.base", "directory")
    (tmp_path / "bin.toml").write_bytes(bytes(range(256)))
    spec = write(tmp_path, SMALL.replace('base = "cluster-impact"', 'base = "bin.toml"'))
    proc = launch(["run", str(spec), "--out", str(tmp_path / "r.h5")], timeout=90)
    assert proc.returncode == 2 and "not UTF-8" in one_error_line(proc.stderr)


@pytest.mark.parametrize("value", ["nan", "inf"])
def test_non_finite_flush_interval_is_refused(tmp_path, value):
    _refused(tmp_path, SMALL, "--flush-interval", ranks=0, extra=("--flush-interval", value))


def test_unwritable_out_folder_is_refused_under_mpi(tmp_path):
    spec = write(tmp_path)
    if os.geteuid() == 0:  # root writes anywhere on a normal file system: use one it cannot write
        folder = Path("/sys")
        try:
            os.close(os.open(folder / f"probe-{os.getpid()}", os.O_CREAT | os.O_WRONLY))
            os.unlink(folder / f"probe-{os.getpid()}")
            pytest.skip("no unwritable folder here")
        except OSError:
            pass
    else:
        folder = tmp_path / "ro"
        folder.mkdir()
        folder.chmod(0o555)
    proc = launch(["run", str(spec), "--out", str(folder / "r.h5")], timeout=90)
    assert proc.returncode == 2, proc.stderr
    assert "cannot create the lock file" in one_error_line(proc.stderr)
    assert not (folder / "r.h5").exists()


# ---------------------------------------------------------------- files and rows


def test_half_created_results_file_is_rebuilt(tmp_path):
    out = tmp_path / "r.h5"
    with h5py.File(out, "w") as f:  # what a crash in the middle of creating it left (issue 11)
        f.attrs["format"] = "sweep-1"
        f.attrs["name"] = "small"
    spec = write(tmp_path)
    proc = launch(["run", str(spec), "--out", str(out)], ranks=0)
    assert proc.returncode == 0, proc.stderr
    assert "half-created" in proc.stderr and "rebuilt" in proc.stderr
    assert len(sweep.load(out)) == 12


def test_results_file_is_never_seen_half_created(tmp_path, monkeypatch):
    # the file appears under its name only once complete: a failure while building it leaves nothing
    from sweep.grid import SweepError, load_sweep
    from sweep.store import Store

    spec = write(tmp_path)

    def broken(self, f):
        f.attrs["format"] = "sweep-1"
        raise OSError("disk full")

    monkeypatch.setattr(Store, "_create", broken)
    with pytest.raises(SweepError, match="cannot create it"):
        Store(tmp_path / "r.h5", load_sweep(spec))
    assert files(tmp_path) == {"sweep.toml"}


def test_failed_rows_have_nan_figures_of_merit(tmp_path):
    grid = "[grid]\nE = [0, 1000, 10000]\nrestitution = [0.8, {e0 = 0.5, e_min = 0.2, v_star = 10}]"
    # the impulse model, whatever the preset's default: a blow-up; a step that fails at t = 0
    # (its state is the initial one: deposition fraction 1.0 before this was fixed)
    points = (
        '[[points]]\nE = 1000\n"near_field.alpha1" = 1e12\n'
        '[[points]]\nE = 10\n"integrator.dt_max" = 0.5\n"integrator.dt0" = 0.5\n"integrator.dt_min" = 0.4\n'
        "[[points]]\nE = 0\n"
    )
    text = SMALL.replace(grid, points).replace("replicas = 2", "replicas = 1")  # SMALL pins the impulse model
    spec = write(tmp_path, text)
    proc = launch(["run", str(spec), "--out", str(tmp_path / "f.h5"), "--quiet"])
    assert proc.returncode == 1, proc.stderr
    frame = sweep.load(tmp_path / "f.h5").set_index("index")
    assert list(frame["status"]) == ["failed", "failed", "done"]
    assert frame.loc[0, "message"].startswith("diverged: particles went")
    assert "below integrator.dt_min" in frame.loc[1, "message"] and frame.loc[1, "t_end"] == 0.0
    fom = [c for c in frame.columns if c.startswith(("fom_", "dep_")) and c != "fom_d_tar"]
    assert frame.loc[[0, 1], fom].isna().all().all()  # not the initial state's figures
    assert frame.loc[2, fom].notna().all()
    assert frame.loc[0, "run_max_wall_penetration"] > 100  # how it failed is kept


def test_plot_of_a_point_with_no_particles_left(tmp_path):
    grid = "[grid]\nE = [0, 1000, 10000]\nrestitution = [0.8, {e0 = 0.5, e_min = 0.2, v_star = 10}]"
    points = '[[points]]\n"particles.velocity" = [0.0, 300.0, 0.0]\n[[points]]\nE = 1000\n'
    spec = write(tmp_path, SMALL.replace(grid, points).replace("replicas = 2", "replicas = 1"))
    out = tmp_path / "g.h5"
    assert launch(["run", str(spec), "--out", str(out), "--quiet"], ranks=0).returncode == 0
    assert sweep.positions(out, sweep.load(out)["point_id"][0]).shape == (0, 3)
    for extra in ([], ["--points", "0"]):
        proc = subprocess.run(
            [sys.executable, "-m", "sweep", "plot", str(out), "--out", str(tmp_path / "c"), *extra],
            capture_output=True,
            text=True,
            env=ENV,
            timeout=120,
        )
        assert proc.returncode == 0 and "Traceback" not in proc.stderr, proc.stderr


# ---------------------------------------------------------------- progress, signals, shared memory


def test_progress_lines_under_mpiexec(tmp_path):
    spec = write(tmp_path, SMALL.replace("duration = 0.04", "duration = 0.1"))
    proc = launch(["run", str(spec), "--out", str(tmp_path / "p.h5"), "--progress-every", "0.05"])
    assert proc.returncode == 0, proc.stderr
    err = proc.stderr
    assert "\r" not in err  # stderr is a pipe: lines, no bar
    assert "sweep: compiling the kernels on rank 0" in err
    assert re.search(r"sweep: kernels ready on rank 0 in \d+\.\d s", err)
    assert re.search(r"sweep: kernels loaded on the other 1 rank\(s\) in \d+\.\d s", err)
    lines = re.findall(
        r"^sweep: (\d+)/12 points, (\d+) failed, elapsed \d+ s, ETA (?:-|\d+ s), [\d.e+]+ points/min$",
        err,
        re.M,
    )
    assert len(lines) >= 4, err
    assert lines[0][0] == "0" and lines[-1][0] == "12"
    assert [int(n) for n, _ in lines] == sorted(int(n) for n, _ in lines)
    assert err.index("kernels loaded") < err.index("0/12 points")


def test_progress_line_format():
    import io

    stream = io.StringIO()
    p = mpi.Progress(10, 2, True, every=0.0, stream=stream)
    p.start -= 120.0
    p.update(False)
    p.update(True)
    lines = stream.getvalue().splitlines()
    assert lines[-1] == "sweep: 4/10 points, 1 failed, elapsed 2 min 00 s, ETA 6 min 00 s, 1 points/min"


def test_stop_request_while_starting_names_the_signal(tmp_path):
    spec = write(tmp_path)
    code = (
        "import os, signal, sys\n"
        "import sweep.mpi as m\n"
        "warm = m._warm_up\n"
        "def early(s):\n"
        "    os.kill(os.getpid(), signal.SIGTERM)\n"
        "    warm(s)\n"
        "m._warm_up = early\n"
        f"sys.exit(m.run_sweep({str(spec)!r}, {str(tmp_path / 'e.h5')!r}, progress=False))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=ENV, timeout=120)
    assert proc.returncode == 3, proc.stderr
    assert "received SIGTERM while starting" in proc.stderr and "SIGSIG" not in proc.stderr


def test_stale_mpich_segments_are_removed(tmp_path):
    if not os.access(mpi.SHM_DIR, os.W_OK):
        pytest.skip("no writable /dev/shm")
    tag = f"{mpi.SHM_PREFIX}reltest{os.getpid()}"
    stale, young, held = (mpi.SHM_DIR / f"{tag}{k}_0" for k in ("a", "b", "c"))
    for path in (stale, young, held):
        path.write_bytes(b"\0" * 64)
    old = time.time() - 3600
    os.utime(stale, (old, old))
    os.utime(held, (old, old))
    keep = open(held, "rb")  # noqa: SIM115 - held open by a live process: in use
    try:
        removed = mpi.remove_stale_shm()
        assert stale.name in removed and not stale.exists()
        assert young.exists() and held.exists()
    finally:
        keep.close()
        for path in (stale, young, held):
            path.unlink(missing_ok=True)


def test_a_killed_run_leaves_no_segment_after_the_next_start(tmp_path):
    if not MPIEXEC or not os.access(mpi.SHM_DIR, os.W_OK):
        pytest.skip("needs mpiexec and /dev/shm")
    # a segment as a kill -9 leaves it: old, mapped by nobody
    ghost = mpi.SHM_DIR / f"{mpi.SHM_PREFIX}reltestkill{os.getpid()}_0"
    ghost.write_bytes(b"\0" * 64)
    old = time.time() - 3600
    os.utime(ghost, (old, old))
    try:
        proc = launch(["run", str(write(tmp_path)), "--out", str(tmp_path / "s.h5")])
        assert proc.returncode == 0, proc.stderr
        assert not ghost.exists()  # (any sweep started on this machine meanwhile may have removed it)
    finally:
        ghost.unlink(missing_ok=True)
