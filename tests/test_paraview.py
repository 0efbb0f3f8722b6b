"""ParaView output (``sweep.paraview``, ``python -m sweep export``) read back: the XML of the
.vtp/.pvd files with xml.etree, the VTKHDF layout with h5py, and both with VTK's own readers
where the ``vtk`` package is installed."""

from __future__ import annotations

import subprocess
import sys
import tomllib
import xml.etree.ElementTree as ET

import h5py
import numpy as np
import pytest
from sweep_common import ENV, SMALL

import solver
from solver.io import write_result
from sweep import paraview as pv
from sweep.grid import parse_sweep
from sweep.point import RESULT_FLOATS
from sweep.store import Store


@pytest.fixture(scope="module")
def run():
    # 60 spheres hitting the wall, a snapshot every 10 steps
    scene = solver.load_scene(
        "cluster-impact",
        {
            "particles.count": 60,
            "particles.sphere_radius": 0.4,
            "duration": 0.04,
            "output.snapshot_every": 10,
        },
    )
    return solver.run(scene)


def _varying_frames():
    rng = np.random.default_rng(0)
    frames = []
    for k, n in enumerate([5, 3, 7]):
        frames.append(
            pv.Frame(
                t=0.1 * k,
                positions=rng.normal(size=(n, 3)),
                arrays={
                    "radius": rng.random(n),
                    "velocity": rng.normal(size=(n, 3)),
                    "id": np.arange(n) + 10 * k,
                    "deposited": np.arange(n) % 2 == 0,
                },
            )
        )
        frames[-1].arrays["deposited"] = frames[-1].arrays["deposited"].astype(np.uint8)
    return frames


def _xml_array(piece, name: str | None = None) -> np.ndarray:
    for el in piece.iter("DataArray"):
        if name is None or el.get("Name") == name:
            comps = int(el.get("NumberOfComponents", "1"))
            kind = float if el.get("type").startswith("Float") else int
            values = np.array([kind(v) for v in (el.text or "").split()])
            return values.reshape(-1, comps) if comps > 1 else values
    raise KeyError(name)


def _expected_frames(run) -> int:
    """The snapshots and the final state, which is not repeated when a snapshot fell on it."""
    last_is_final = bool(run.snapshots) and run.snapshots[-1][0] == run.t
    return len(run.snapshots) + (0 if last_is_final else 1)


def test_frames_of_a_run_carry_snapshots_and_the_final_state(run):
    frames = pv.frames_from_result(run)
    assert len(frames) == _expected_frames(run) and frames[-1].t == run.t
    last = frames[-1]
    assert np.array_equal(last.positions, run.positions) and np.array_equal(last.arrays["id"], run.ids)
    assert np.array_equal(last.arrays["velocity"], run.velocities)
    assert set(last.arrays) == {"radius", "charge", "deposited", "wall_distance", "velocity", "id"}
    assert np.allclose(last.arrays["radius"], 0.05) and np.allclose(last.arrays["charge"], 1.0)
    # deposited: touching the wall (x = 6, facing -x) within the skin, as the figures of merit count them
    assert int(last.arrays["deposited"].sum()) == run.fom_deposited["count"]
    assert np.allclose(last.arrays["wall_distance"], 6.0 - run.positions[:, 0])


def test_pvd_and_vtp_are_well_formed_and_exact(run, tmp_path):
    frames = pv.frames_from_result(run)
    pvd = pv.write(tmp_path / "run.pvd", frames)[0]
    root = ET.parse(pvd).getroot()
    assert root.tag == "VTKFile" and root.get("type") == "Collection"
    sets = root.find("Collection").findall("DataSet")
    assert len(sets) == len(frames)
    assert [float(s.get("timestep")) for s in sets] == [f.t for f in frames]
    for ds, fr in zip(sets, frames, strict=True):
        vtp = ET.parse(tmp_path / ds.get("file")).getroot()
        assert vtp.get("type") == "PolyData"
        piece = vtp.find("PolyData/Piece")
        assert int(piece.get("NumberOfPoints")) == fr.count == int(piece.get("NumberOfVerts"))
        assert np.array_equal(_xml_array(piece.find("Points")), fr.positions)
        for name, values in fr.arrays.items():
            assert np.array_equal(_xml_array(piece.find("PointData"), name), values), name
        assert np.array_equal(_xml_array(piece.find("Verts"), "offsets"), np.arange(1, fr.count + 1))
        assert float(vtp.find("PolyData/FieldData/DataArray").text) == fr.t
    single = pv.write(tmp_path / "final.vtp", frames)[0]
    piece = ET.parse(single).getroot().find("PolyData/Piece")
    assert int(piece.get("NumberOfPoints")) == frames[-1].count


def test_vtkhdf_layout(tmp_path):
    frames = _varying_frames()
    path = pv.write(tmp_path / "v.vtkhdf", frames)[0]
    with h5py.File(path, "r") as f:
        root = f["VTKHDF"]
        assert list(root.attrs["Version"]) == [2, 0] and root.attrs["Type"] == b"PolyData"
        assert list(root["NumberOfPoints"]) == [5, 3, 7] and root["Points"].shape == (15, 3)
        assert list(root["Vertices/NumberOfCells"]) == [5, 3, 7]
        assert list(root["Vertices/Offsets"]) == [0, 1, 2, 3, 4, 5, 0, 1, 2, 3, 0, 1, 2, 3, 4, 5, 6, 7]
        steps = root["Steps"]
        assert steps.attrs["NSteps"] == 3 and list(steps["Values"]) == [0.0, 0.1, 0.2]
        assert list(steps["PointOffsets"]) == [0, 5, 8]
        assert list(steps["PointDataOffsets/velocity"]) == [0, 5, 8]
        assert steps["CellOffsets"].shape == (3, 4) and list(steps["CellOffsets"][:, 0]) == [0, 5, 8]
        assert np.array_equal(root["PointData/velocity"][5:8], frames[1].arrays["velocity"])


def test_vtk_reads_both_formats_back(run, tmp_path):
    vtk = pytest.importorskip("vtk")
    from vtkmodules.util.numpy_support import vtk_to_numpy

    for frames in (_varying_frames(), pv.frames_from_result(run)):
        path = pv.write(tmp_path / "r.vtkhdf", frames)[0]
        reader = vtk.vtkHDFReader()
        reader.SetFileName(str(path))
        reader.UpdateInformation()
        for fr in frames:
            reader.GetOutputInformation(0).Set(vtk.vtkStreamingDemandDrivenPipeline.UPDATE_TIME_STEP(), fr.t)
            reader.Update()
            out = reader.GetOutputDataObject(0)
            assert out.GetNumberOfPoints() == fr.count == out.GetNumberOfVerts()
            assert np.array_equal(vtk_to_numpy(out.GetPoints().GetData()), fr.positions)
            for name, values in fr.arrays.items():
                assert np.array_equal(vtk_to_numpy(out.GetPointData().GetArray(name)), values), name
    xml = vtk.vtkXMLPolyDataReader()
    xml.SetFileName(str(pv.write(tmp_path / "f.vtp", frames)[0]))
    xml.Update()
    assert np.array_equal(vtk_to_numpy(xml.GetOutput().GetPoints().GetData()), frames[-1].positions)


def test_export_of_a_run_file_and_a_sweep_point(run, tmp_path):
    write_result(run, tmp_path / "run.h5")
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "sweep",
            "export",
            str(tmp_path / "run.h5"),
            "--out",
            str(tmp_path / "run.vtkhdf"),
        ],
        capture_output=True,
        text=True,
        env=ENV,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    with h5py.File(tmp_path / "run.vtkhdf", "r") as f:
        assert f["VTKHDF/Steps"].attrs["NSteps"] == _expected_frames(run)
        assert np.array_equal(f["VTKHDF/Points"][-len(run.positions) :], run.positions)

    sweep = parse_sweep(tomllib.loads(SMALL), SMALL)
    store = Store(tmp_path / "r.h5", sweep)
    positions = np.column_stack([np.full(40, 5.95), np.linspace(-1, 1, 40), np.zeros(40)])
    positions[:10, 0] = 5.0
    for point in sweep.points:
        row = {key: 0.0 for key in RESULT_FLOATS}
        row.update({"status": "done", "message": "", "version": "test", "t_end": 0.04})
        store.write_row(point, row, positions, 0, "host", 1)
    store.close()
    out = pv.export(tmp_path / "r.h5", tmp_path / "p.vtp", point="3")[0]
    piece = ET.parse(out).getroot().find("PolyData/Piece")
    assert int(piece.get("NumberOfPoints")) == 40
    pd = piece.find("PointData")
    assert np.array_equal(_xml_array(pd, "deposited"), (np.arange(40) >= 10).astype(int))
    assert np.allclose(_xml_array(pd, "radius"), 0.05) and np.array_equal(_xml_array(pd, "id"), np.arange(40))
    assert pd.find("DataArray[@Name='velocity']") is None  # not stored for sweep points: not invented
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "sweep",
            "export",
            str(tmp_path / "r.h5"),
            "--out",
            str(tmp_path / "x.vtkhdf"),
        ],
        capture_output=True,
        text=True,
        env=ENV,
        timeout=60,
    )
    assert proc.returncode == 2 and "name the point" in proc.stderr
