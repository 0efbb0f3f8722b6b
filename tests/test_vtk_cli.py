"""``python -m solver run SCENE --vtk FILE`` (solver/vtk.py): the run's snapshots and final state
for ParaView, read back with h5py (and VTK's reader where the ``vtk`` package is installed),
and the target refused like ``--out``, before anything runs."""

from __future__ import annotations

import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import h5py
import numpy as np
import pytest

import solver
from solver import vtk

ROOT = Path(__file__).resolve().parents[1]
TINY = ["head-on", "--set", "duration=0.05", "--set", "output.snapshot_every=5", "--quiet"]


def cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT)
    return subprocess.run(
        [sys.executable, "-m", "solver", *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=120
    )


@pytest.fixture(scope="module")
def expected():
    """The same run in-process: the frames the CLI must have written (the solver is deterministic)."""
    scene = solver.load_scene("head-on", {"duration": 0.05, "output.snapshot_every": 5})
    return vtk.frames_from_result(solver.run(scene))


def test_vtkhdf_holds_snapshots_and_final_state(tmp_path, expected):
    proc = cli("run", *TINY, "--vtk", "h.vtkhdf", "--out", "run.h5", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert len(expected) > 2 and expected[-1].t == pytest.approx(0.05)
    with h5py.File(tmp_path / "h.vtkhdf", "r") as f:
        root = f["VTKHDF"]
        assert root.attrs["Type"] == b"PolyData"
        steps = root["Steps"]
        assert steps.attrs["NSteps"] == len(expected)
        assert np.array_equal(steps["Values"][()], [fr.t for fr in expected])
        assert list(root["NumberOfPoints"]) == [fr.count for fr in expected]
        assert np.array_equal(root["Points"][()], np.concatenate([fr.positions for fr in expected]))
        for name in ("radius", "charge", "velocity", "id"):
            values = np.concatenate([fr.arrays[name] for fr in expected])
            assert np.array_equal(root["PointData"][name][()], values), name
    # the same frames as the run file's own export
    from_file = vtk.frames_from_run_file(tmp_path / "run.h5")
    assert [fr.t for fr in from_file] == [fr.t for fr in expected]
    assert np.array_equal(from_file[-1].positions, expected[-1].positions)


def test_vtk_reads_the_cli_file(tmp_path, expected):
    pytest.importorskip("vtk")
    from vtkmodules.util.numpy_support import vtk_to_numpy
    from vtkmodules.vtkCommonExecutionModel import vtkStreamingDemandDrivenPipeline
    from vtkmodules.vtkIOHDF import vtkHDFReader

    assert cli("run", *TINY, "--vtk", "r.vtkhdf", cwd=tmp_path).returncode == 0
    reader = vtkHDFReader()
    reader.SetFileName(str(tmp_path / "r.vtkhdf"))
    reader.UpdateInformation()
    for fr in expected:
        reader.GetOutputInformation(0).Set(vtkStreamingDemandDrivenPipeline.UPDATE_TIME_STEP(), fr.t)
        reader.Update()
        out = reader.GetOutputDataObject(0)
        assert out.GetNumberOfPoints() == fr.count
        assert np.array_equal(vtk_to_numpy(out.GetPoints().GetData()), fr.positions)
        assert np.array_equal(vtk_to_numpy(out.GetPointData().GetArray("velocity")), fr.arrays["velocity"])


def test_pvd_and_vtp(tmp_path, expected):
    assert cli("run", *TINY, "--vtk", "s.pvd", cwd=tmp_path).returncode == 0
    sets = ET.parse(tmp_path / "s.pvd").getroot().find("Collection").findall("DataSet")
    assert [float(s.get("timestep")) for s in sets] == [fr.t for fr in expected]
    assert all((tmp_path / s.get("file")).is_file() for s in sets)
    assert cli("run", *TINY, "--vtk", "f.vtp", cwd=tmp_path).returncode == 0
    piece = ET.parse(tmp_path / "f.vtp").getroot().find("PolyData/Piece")
    assert int(piece.get("NumberOfPoints")) == expected[-1].count


@pytest.mark.parametrize(
    "target, setup, force, words",
    [
        ("x.txt", None, False, "allowed suffixes"),
        ("d.vtkhdf", "dir", True, "is a directory"),
        ("missing/x.vtkhdf", None, False, "does not exist"),
        ("old.vtkhdf", "file", False, "--force to replace it"),
        ("locked.vtkhdf", "lock", True, "locked by a sweep"),
        ("run.h5", None, False, "is the --out file"),
    ],
)
def test_bad_targets_refused_before_running(tmp_path, target, setup, force, words):
    path = tmp_path / target
    if setup == "dir":
        path.mkdir()
    elif setup == "file":
        path.write_bytes(b"keep")
    elif setup == "lock":
        Path(f"{path}.lock").write_text("host 1")
    args = ["run", *TINY, "--vtk", target, "--out", "run.h5"] + (["--force"] if force else [])
    proc = cli(*args, cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: --vtk '{target}'") and words in lines[0]
    assert not (tmp_path / "run.h5").exists()  # nothing ran
    if setup == "file":
        assert path.read_bytes() == b"keep"


def test_force_replaces_an_old_file(tmp_path):
    (tmp_path / "old.vtkhdf").write_bytes(b"old")
    assert cli("run", *TINY, "--vtk", "old.vtkhdf", "--force", cwd=tmp_path).returncode == 0
    with h5py.File(tmp_path / "old.vtkhdf", "r") as f:
        assert "VTKHDF" in f


def test_the_solver_imports_nothing_of_sweep():
    code = (
        "import sys, solver, solver.vtk, solver.cli\n"
        "print(any(m.split('.')[0] == 'sweep' for m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert out.stdout.strip() == "False", out.stderr
