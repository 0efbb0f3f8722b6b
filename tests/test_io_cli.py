"""HDF5 result files (solver/io.py) and the command line (solver/cli.py)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import h5py
import numba
import numpy as np
import pytest

import solver
from solver.io import read_result, write_result
from solver.scene import load_scene, preset_names

ROOT = Path(__file__).resolve().parents[1]
TIMEOUT = 120


def cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT)
    return subprocess.run(
        [sys.executable, "-m", "solver", *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=TIMEOUT,
    )


def strict_json(text: str):
    """json.loads that refuses NaN/Infinity (not JSON)."""

    def refuse(name):
        raise ValueError(f"non-JSON constant {name}")

    return json.loads(text, parse_constant=refuse)


# ----------------------------------------------------------------------------- HDF5 round trip


@pytest.fixture(scope="module")
def head_on_file(tmp_path_factory):
    result = solver.run(load_scene("head-on"))
    path = tmp_path_factory.mktemp("io") / "head-on.h5"
    assert write_result(result, path) == path
    return result, path


def test_write_read_round_trip(head_on_file):
    result, path = head_on_file
    assert not path.with_name(path.name + ".part").exists()  # written, then renamed
    data = read_result(path)
    assert data["scene"] == result.scene == load_scene("head-on")
    assert data["status"] == "done" and data["complete"] is True and data["message"] == ""
    assert data["t"] == pytest.approx(0.3, rel=1e-12)  # the preset's duration
    final = data["final"]
    np.testing.assert_array_equal(final["positions"], result.positions)
    np.testing.assert_array_equal(final["velocities"], result.velocities)
    np.testing.assert_array_equal(final["radii"], result.radii)
    np.testing.assert_array_equal(final["masses"], result.masses)
    np.testing.assert_array_equal(final["ids"], result.ids)
    np.testing.assert_array_equal(final["removed_ids"], result.removed_ids)
    np.testing.assert_array_equal(data["dt"], result.dt_series)
    np.testing.assert_array_equal(data["ledger"], np.asarray(result.ledger["rows"], float))
    assert sorted(data["traces"]) == [0, 1]
    for pid, rows in result.traces.items():
        np.testing.assert_array_equal(data["traces"][pid], rows)
    assert data["summary"] == strict_json(json.dumps(result.to_json()))
    # the physics that was stored: equal masses, approach at 1 m/s each, dv = 2,
    # e = 0.5 (1 - 2/10) = 0.4, so they leave at -0.4 and +0.4 along x
    np.testing.assert_allclose(final["velocities"], [[-0.4, 0, 0], [0.4, 0, 0]], atol=1e-9)


def test_provenance(head_on_file):
    _, path = head_on_file
    prov = read_result(path)["provenance"]
    assert prov["package_version"] == solver.__version__
    assert isinstance(prov["git_commit"], str) and prov["git_commit"]
    assert prov["numpy"] == np.__version__
    assert prov["numba"] == numba.__version__
    assert prov["seed"] == "0"  # the preset has no seed: the default 0
    with h5py.File(path, "r") as f:
        assert f.attrs["format"] == "solver-run-1"


# ----------------------------------------------------------------------------- CLI


def test_cli_scenes_lists_every_preset(tmp_path):
    out = cli("scenes", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.strip().splitlines()
    assert [line.split()[0] for line in lines] == preset_names()
    for line in lines:
        name, description = line.split(None, 1)
        assert description.strip() == load_scene(name).description


@pytest.fixture(scope="module")
def head_on_json(tmp_path_factory):
    return cli("run", "head-on", "--json", cwd=tmp_path_factory.mktemp("cli"))


def test_cli_run_json(head_on_json):
    out = head_on_json
    assert out.returncode == 0, out.stderr
    assert out.stdout.count("\n") == 1  # one JSON object on one line
    summary = strict_json(out.stdout)
    assert isinstance(summary, dict)
    for key in ("fom", "fom_deposited", "steps", "wall_time_s", "analysis"):
        assert key in summary
    steps = summary["steps"]
    for key in ("accepted", "rejected", "iterations_mean", "dt_min", "dt_max"):
        assert key in steps
    # 0.3 s at steps of at most dt_max = 0.0025 s: at least 0.3/0.0025 = 120 accepted steps
    assert steps["accepted"] >= 120
    assert 0.0 < steps["dt_min"] <= steps["dt_max"] <= 0.0025 * (1 + 1e-12)
    assert summary["status"] == "done" and summary["t"] == pytest.approx(0.3)
    # e = 0.5 (1 - 2/10) = 0.4: u_i' = -0.4, u_j' = +0.4
    assert summary["analysis"]["restitution"] == pytest.approx(0.4, rel=1e-12)
    assert summary["analysis"]["u_i"] == pytest.approx(-0.4, rel=1e-9)
    assert summary["analysis"]["u_j"] == pytest.approx(0.4, rel=1e-9)
    # the empty deposited population (no wall) gives null, not NaN, in the JSON
    assert summary["fom_deposited"]["count"] == 0 and summary["fom_deposited"]["mean_x"] is None


def test_cli_run_out_then_show(tmp_path):
    run = cli("run", "sliding", "--out", "X.h5", "--quiet", cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    assert (tmp_path / "X.h5").exists()
    assert "scene sliding: done" in run.stdout
    show = cli("show", "X.h5", cwd=tmp_path)
    assert show.returncode == 0, show.stderr
    assert "scene 'sliding', status done" in show.stdout
    assert f"numpy {np.__version__}" in show.stdout and f"numba {numba.__version__}" in show.stdout
    assert "Traceback" not in show.stderr
    # the sliding analysis is shown: s = m v0^2/(2 qE mu_d) = (pi/3) 25/(2 * 1000 * 0.1) = 0.1309 m
    assert "distance_exact = 0.1309" in show.stdout


@pytest.fixture(scope="module")
def end_to_end(tmp_path_factory):
    where = tmp_path_factory.mktemp("e2e")
    out = cli(
        "run",
        "cluster-impact",
        "--set",
        "particles.count=200",
        "--set",
        "duration=0.05",
        "--json",
        "--out",
        "f.h5",
        cwd=where,
    )
    return out, where / "f.h5"


def test_cli_end_to_end(end_to_end):
    out, path = end_to_end
    assert out.returncode == 0, out.stderr
    assert "Traceback" not in out.stderr
    summary = strict_json(out.stdout)
    assert summary["status"] == "done" and summary["complete"] is True
    assert summary["t"] == pytest.approx(0.05, rel=1e-9)
    fom = summary["fom"]
    for key in ("deposition_fraction", "mean_x", "var_x", "mean_d", "var_d", "removed"):
        assert key in fom and fom[key] is not None
    # remaining + removed = the 200 that started; a fraction of the initial count lies in [0, 1]
    assert fom["count"] + fom["removed"] == 200
    assert 0.0 <= fom["deposition_fraction"] <= 1.0
    # everything stays on the domain side of the wall (x < 6) up to the reported penetration
    pen = summary["overlap"]["run_max_wall_penetration"]
    assert fom["mean_x"] < 6.0 - 0.05 * (1.0 - pen)
    data = read_result(path)
    assert data["status"] == "done" and data["complete"] is True
    assert data["scene"].particles.count == 200 and data["scene"].duration == 0.05
    assert data["final"]["positions"].shape == (fom["count"], 3)
    assert data["provenance"]["seed"] == "1"  # the preset's seed
    assert data["summary"] == summary
    assert data["final"]["positions"][:, 0].max() <= 6.0 - 0.05 + pen * 0.05 + 1e-12


def _bad_inputs(tmp: Path):
    (tmp / "bad.toml").write_text("duration = = 1\n")
    (tmp / "notes.txt").write_text("not an HDF5 file\n")
    return {
        "unknown key": ("run", "head-on", "--set", "bogus=1"),
        "unknown table key": ("run", "head-on", "--set", "contact.bogus=1"),
        "bad value": ("run", "head-on", "--set", "contact.restitution=2"),
        "bad type": ("run", "head-on", "--set", 'duration="long"'),
        "missing scene file": ("run", "no-such-scene.toml"),
        "unknown preset": ("run", "no-such-preset"),
        "invalid toml": ("run", "bad.toml"),
        "malformed --set": ("run", "head-on", "--set", "garbage"),
        "empty key": ("run", "head-on", "--set", "=3"),
        "overlapping positions": ("run", "head-on", "--set", "particles.positions=[[0,0,0],[0.05,0,0]]"),
        "missing result file": ("show", "missing.h5"),
        "not hdf5": ("show", "notes.txt"),
        "unknown command": ("frobnicate",),
        "missing argument": ("run",),
    }


BAD_CASES = [
    "unknown key",
    "unknown table key",
    "bad value",
    "bad type",
    "missing scene file",
    "unknown preset",
    "invalid toml",
    "malformed --set",
    "empty key",
    "overlapping positions",
    "missing result file",
    "not hdf5",
    "unknown command",
    "missing argument",
]


def assert_bad_input(out: subprocess.CompletedProcess) -> None:
    assert out.returncode == 2, (out.returncode, out.stderr)
    assert "Traceback" not in out.stderr
    lines = out.stderr.splitlines()
    assert len(lines) == 1, out.stderr
    assert lines[0].startswith("error:")
    assert out.stdout == ""


@pytest.mark.parametrize("case", BAD_CASES)
def test_cli_bad_input_exits_2(case, tmp_path):
    cases = _bad_inputs(tmp_path)
    assert set(cases) == set(BAD_CASES)
    args = cases[case]
    assert_bad_input(cli(*args, cwd=tmp_path))


def test_cli_bad_input_names_the_key(tmp_path):
    out = cli("run", "head-on", "--set", "contact.restitution=2", cwd=tmp_path)
    assert "contact.restitution" in out.stderr and "2.0" in out.stderr


def test_cli_show_foreign_hdf5(tmp_path):
    with h5py.File(tmp_path / "foreign.h5", "w") as f:
        f["x"] = np.arange(3)
    assert_bad_input(cli("show", "foreign.h5", cwd=tmp_path))


def test_cli_show_directory(tmp_path):
    (tmp_path / "adir").mkdir()
    assert_bad_input(cli("show", "adir", cwd=tmp_path))


@pytest.fixture(scope="module")
def failed_run(tmp_path_factory):
    # gyration: m = 2000 * 4/3 pi 0.05^3 = pi/3, omega = q B/m = 100 * 3/pi = 95.49 1/s;
    # dt = 0.0523: omega dt = 4.99, phi omega dt = 2.5 > 1, the fixed-point iteration cannot contract
    where = tmp_path_factory.mktemp("fail")
    out = cli(
        "run",
        "gyration",
        "--set",
        'integrator.method="fixed-phi"',
        "--set",
        "integrator.dt0=0.0523",
        "--out",
        "g.h5",
        "--json",
        cwd=where,
    )
    return out, where / "g.h5"


def test_cli_failed_run_exits_1_and_writes_file(failed_run):
    out, path = failed_run
    assert out.returncode == 1, out.stderr
    assert "Traceback" not in out.stderr
    errors = [line for line in out.stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 1
    assert "run failed" in errors[0] and "did not converge" in errors[0] and "g.h5" in errors[0]
    summary = strict_json(out.stdout)
    assert summary["status"] == "failed" and summary["complete"] is False
    assert path.exists()
    data = read_result(path)
    assert data["status"] == "failed"
    assert data["complete"] is False
    assert "did not converge" in data["message"]
    assert data["t"] == 0.0  # it failed on the first step
    assert data["scene"].integrator.method == "fixed-phi" and data["scene"].integrator.dt0 == 0.0523
    show = cli("show", str(path), cwd=path.parent)
    assert show.returncode == 0 and "status failed (incomplete)" in show.stdout


def test_cli_run_refuses_missing_out_folder_before_running(tmp_path):
    # A bad --out is bad input: refused at once (exit 2), before the simulation runs
    # (the full 1 s reference scene would take many seconds).
    import time

    start = time.perf_counter()
    proc = cli("run", "cluster-impact", "--out", str(tmp_path / "missing" / "x.h5"), cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stderr.startswith("error:") and "does not exist" in proc.stderr
    assert time.perf_counter() - start < 60
