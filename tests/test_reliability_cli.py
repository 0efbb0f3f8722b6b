"""``solver run --out`` never clobbers: existing files need --force; a sweep's results file,
a locked file, the scene file itself and directories are refused, before computing;
``solver show`` says "not a solver run file" for anything else."""

from __future__ import annotations

import hashlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import pytest
from sweep_common import ENV, SMALL

import sweep
from solver.io import read_result

ROOT = Path(__file__).resolve().parents[1]


def cli(*args: str, cwd: Path, timeout: int = 120) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "solver", *args],
        cwd=cwd,
        env=ENV,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def digest(path: Path) -> tuple:
    return hashlib.sha256(path.read_bytes()).hexdigest(), path.stat().st_mtime_ns


def refused(proc: subprocess.CompletedProcess, *words: str) -> None:
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    for word in words:
        assert word in lines[0], lines[0]
    assert proc.stdout == ""  # refused before computing: no summary


@pytest.fixture(scope="module")
def small_sweep(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("sw")
    spec = tmp / "sweep.toml"
    spec.write_text(SMALL.replace("replicas = 2", "replicas = 1"))
    proc = subprocess.run(
        [sys.executable, "-m", "sweep", "run", str(spec), "--out", str(tmp / "r.h5"), "--quiet"],
        env=ENV,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    return tmp / "r.h5"


def test_existing_file_needs_force(tmp_path):
    (tmp_path / "notes.txt").write_text("my notes\n")
    before = digest(tmp_path / "notes.txt")
    refused(cli("run", "head-on", "--out", "notes.txt", cwd=tmp_path), "notes.txt", "--force")
    assert digest(tmp_path / "notes.txt") == before
    assert cli("run", "head-on", "--out", "a.h5", "--quiet", cwd=tmp_path).returncode == 0
    first = digest(tmp_path / "a.h5")
    refused(cli("run", "head-on", "--out", "a.h5", cwd=tmp_path), "a.h5", "solver run file", "--force")
    assert digest(tmp_path / "a.h5") == first
    proc = cli("run", "head-on", "--out", "a.h5", "--force", "--quiet", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert digest(tmp_path / "a.h5") != first and read_result(tmp_path / "a.h5")["status"] == "done"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.h5", "notes.txt"]  # no .part left


def test_scene_file_itself_is_never_replaced(tmp_path):
    scene = tmp_path / "s.toml"
    scene.write_text((ROOT / "solver" / "presets" / "head-on.toml").read_text())
    before = digest(scene)
    for extra in ([], ["--force"]):
        refused(cli("run", "s.toml", "--out", "s.toml", *extra, cwd=tmp_path), "s.toml", "scene file itself")
    assert digest(scene) == before


def test_directory_is_refused_before_computing(tmp_path):
    (tmp_path / "d").mkdir()
    start = time.perf_counter()
    refused(cli("run", "cluster-impact", "--out", "d", "--force", cwd=tmp_path), "'d'", "directory")
    assert time.perf_counter() - start < 30  # the 1 s, 1000-particle scene was not run
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d"] and not any((tmp_path / "d").iterdir())


def test_sweep_results_file_is_never_replaced(tmp_path, small_sweep):
    out = tmp_path / "r.h5"
    out.write_bytes(small_sweep.read_bytes())
    before = digest(out)
    for extra in ([], ["--force"]):
        refused(cli("run", "head-on", "--out", "r.h5", *extra, cwd=tmp_path), "r.h5", "sweep's results file")
    assert digest(out) == before and len(sweep.load(out)) == 6


def test_file_of_a_running_sweep_is_refused(tmp_path):
    spec = tmp_path / "sweep.toml"
    spec.write_text(
        SMALL.replace("replicas = 2", "replicas = 1")
        .replace("duration = 0.04", "duration = 0.5")
        .replace('"particles.count" = 40', '"particles.count" = 120')
        .replace('"particles.sphere_radius" = 0.4', '"particles.sphere_radius" = 0.55')
    )
    live = subprocess.Popen(
        [sys.executable, "-m", "sweep", "run", str(spec), "--out", "live.h5", "--quiet"],
        cwd=tmp_path,
        env=ENV,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.time() + 60
        while not (tmp_path / "live.h5.lock").exists() and time.time() < deadline:
            time.sleep(0.05)
        assert (tmp_path / "live.h5.lock").exists()
        refused(cli("run", "head-on", "--out", "live.h5", "--force", cwd=tmp_path), "live.h5", "locked")
        _, err = live.communicate(timeout=300)
    finally:
        if live.poll() is None:
            live.send_signal(signal.SIGKILL)
            live.wait()
    assert live.returncode == 0, err
    assert "completed: 6 points" in err and len(sweep.load(tmp_path / "live.h5")) == 6


def test_target_that_becomes_protected_while_computing_is_kept(tmp_path, monkeypatch, capsys):
    # a sweep takes the file while the run computes: the run goes to a name of its own
    import importlib

    import solver.cli

    runner = importlib.import_module("solver.run")  # the module (solver.run is also the function)
    real = runner.run

    def run_and_lock(scene, progress=False):
        result = real(scene, progress)
        (tmp_path / "x.h5.lock").write_text("{}")
        return result

    monkeypatch.setattr(runner, "run", run_and_lock)
    monkeypatch.chdir(tmp_path)
    code = solver.cli.main(["run", "head-on", "--out", "x.h5", "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and "locked" in err and f"x.h5.{os.getpid()}.h5" in err
    assert not (tmp_path / "x.h5").exists()
    assert read_result(tmp_path / f"x.h5.{os.getpid()}.h5")["status"] == "done"


def test_failed_write_leaves_no_partial_file(tmp_path, monkeypatch):
    import solver
    import solver.io
    from solver.scene import load_scene

    result = solver.run(load_scene("head-on"))

    def broken(result, tmp):
        tmp.write_bytes(b"half")
        raise OSError("No space left on device")

    monkeypatch.setattr(solver.io, "_write", broken)
    with pytest.raises(OSError):
        solver.io.write_result(result, tmp_path / "x.h5")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("make", ["text", "truncated", "sweep", "directory", "empty"])
def test_show_says_not_a_run_file(tmp_path, make, small_sweep):
    path = tmp_path / "f.h5"
    if make == "text":
        path.write_text("hello\n")
    elif make == "truncated":
        assert cli("run", "head-on", "--out", "full.h5", "--quiet", cwd=tmp_path).returncode == 0
        path.write_bytes((tmp_path / "full.h5").read_bytes()[:3000])
    elif make == "sweep":
        path.write_bytes(small_sweep.read_bytes())
    elif make == "directory":
        path.mkdir()
    else:
        with h5py.File(path, "w"):
            pass
    proc = cli("show", "f.h5", cwd=tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "f.h5" in lines[0] and "not a" in lines[0] and "run file" in lines[0], lines


@pytest.mark.parametrize("make", ["directory", "latin-1", "binary"])
def test_unreadable_scene_file_is_named(tmp_path, make):
    path = tmp_path / "s.toml"
    if make == "directory":
        path.mkdir()
    elif make == "latin-1":
        path.write_bytes('name = "caf\xe9"\n'.encode("latin-1"))
    else:
        path.write_bytes(bytes(range(256)))
    refused(cli("run", "s.toml", cwd=tmp_path), "s.toml")


def test_a_billion_particles_is_refused_before_allocating(tmp_path):
    start = time.perf_counter()
    refused(
        cli("run", "cluster-impact", "--set", "particles.count=1000000000", cwd=tmp_path),
        "particles.count",
        "memory",
    )
    assert time.perf_counter() - start < 30
