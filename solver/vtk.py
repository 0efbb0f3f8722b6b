"""Particle states for ParaView: VTKHDF (one file, time steps inside) or VTK XML PolyData
(``.vtp`` per time step plus a ``.pvd`` time series), written with numpy and h5py only.

What is written per time step: the particle centres as points (one vertex cell each, so
every ParaView representation shows them) and the point arrays

    radius (m), charge (C), deposited (0/1: touching the wall within the contact skin,
    docs/model.md section 6), wall_distance (m, of the centre from the wall), and where
    known velocity (m/s, 3 components) and id (the particle's index in the scene);

the time of each step is the time series' time (VTKHDF ``Steps/Values``, the ``.pvd``
``timestep``, a ``TimeValue`` field array in each ``.vtp``).

Sources: a solver run (:func:`frames_from_result` for a ``RunResult``,
:func:`frames_from_run_file` for its HDF5 file: its snapshots and final state);
``sweep.paraview`` adds a sweep point. :func:`write` picks the format from the file name:
``.vtkhdf`` (or ``.hdf``) VTKHDF, needs ParaView 5.12 or later for particles (PolyData);
``.pvd`` a time series of ``.vtp`` files in a folder beside it, and ``.vtp`` one state (the
last), both readable by any ParaView. ``python -m solver run SCENE --vtk FILE`` writes the
run's snapshots (``output.snapshot_every``) and final state this way.

In ParaView: File > Open the file, Apply; the representation "Point Gaussian" (shader
preset "Sphere", "Scale By Array" ``radius``, "Use Scale Function" off) draws the spheres
at their size; colour by ``deposited``, ``wall_distance`` or ``velocity``; the time controls
step through the snapshots.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from xml.sax.saxutils import quoteattr

import h5py
import numpy as np

from .io import put_array as _put  # chunked by rows, gzip-compressed

VTKHDF_VERSION = (2, 0)


#: the per-point datasets of a VTKHDF file (points, point data, vertex offsets and
#: connectivity) are chunked by whole rows (1 MiB at most) and gzip-compressed after the
#: shuffle filter, as ``solver/io.py`` writes run files: VTK's HDF5 (ParaView) and h5py
#: read it without a plugin
@dataclass
class Frame:
    """One time step: time t (s), positions (n, 3) in m, point arrays by name ((n,) or (n, 3))."""

    t: float
    positions: np.ndarray
    arrays: dict = field(default_factory=dict)

    @property
    def count(self) -> int:
        return int(self.positions.shape[0])


# ---------------------------------------------------------------- writers


def _check(frames: list[Frame]) -> None:
    if not frames:
        raise ValueError("no time steps to write")
    names = list(frames[0].arrays)
    for fr in frames:
        if list(fr.arrays) != names:
            raise ValueError("every time step must carry the same arrays")
        for name, a in fr.arrays.items():
            if np.asarray(a).shape[0] != fr.count:
                raise ValueError(f"array {name!r}: {np.asarray(a).shape[0]} values for {fr.count} points")


def write_vtkhdf(path: str | Path, frames: list[Frame]) -> Path:
    """A VTKHDF PolyData file; with more than one frame a temporal one (``Steps``)."""
    _check(frames)
    path = Path(path)
    tmp = path.with_name(path.name + ".part")
    counts = np.array([fr.count for fr in frames], np.int64)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    steps = len(frames)
    with h5py.File(tmp, "w") as f:
        root = f.create_group("VTKHDF")
        root.attrs["Version"] = np.array(VTKHDF_VERSION, np.int64)
        kind = b"PolyData"
        root.attrs.create("Type", kind, dtype=h5py.string_dtype("ascii", len(kind)))
        root.create_dataset("NumberOfPoints", data=counts)
        _put(
            root,
            "Points",
            np.concatenate([np.asarray(fr.positions, np.float64).reshape(-1, 3) for fr in frames]),
        )
        # one vertex per particle; no lines, polygons or strips
        for name in ("Vertices", "Lines", "Polygons", "Strips"):
            g = root.create_group(name)
            if name == "Vertices":
                g.create_dataset("NumberOfCells", data=counts)
                g.create_dataset("NumberOfConnectivityIds", data=counts)
                _put(g, "Offsets", np.concatenate([np.arange(n + 1, dtype=np.int64) for n in counts]))
                _put(g, "Connectivity", np.concatenate([np.arange(n, dtype=np.int64) for n in counts]))
            else:
                g.create_dataset("NumberOfCells", data=np.zeros(steps, np.int64))
                g.create_dataset("NumberOfConnectivityIds", data=np.zeros(steps, np.int64))
                g.create_dataset("Offsets", data=np.zeros(steps, np.int64))
                g.create_dataset("Connectivity", data=np.zeros(0, np.int64))
        pd = root.create_group("PointData")
        for name in frames[0].arrays:
            _put(pd, name, np.concatenate([np.asarray(fr.arrays[name]) for fr in frames]))
        root.create_group("CellData")
        root.create_group("FieldData")
        if steps > 1:
            st = root.create_group("Steps")
            st.attrs["NSteps"] = steps
            st.create_dataset("Values", data=np.array([fr.t for fr in frames], np.float64))
            st.create_dataset("PartOffsets", data=np.arange(steps, dtype=np.int64))
            st.create_dataset("NumberOfParts", data=np.ones(steps, np.int64))
            st.create_dataset("PointOffsets", data=starts)
            cells = np.zeros((steps, 4), np.int64)
            cells[:, 0] = starts  # vertices: one per point; the other cell kinds stay empty
            st.create_dataset("CellOffsets", data=cells)
            st.create_dataset("ConnectivityIdOffsets", data=cells.copy())
            po = st.create_group("PointDataOffsets")
            for name in frames[0].arrays:
                po.create_dataset(name, data=starts)
            st.create_group("CellDataOffsets")
            st.create_group("FieldDataOffsets")
    tmp.replace(path)
    return path


_VTK_TYPES = {"f": "Float64", "i": "Int64", "u": "UInt8", "b": "UInt8"}


def _data_array(name: str | None, values: np.ndarray, indent: str) -> str:
    a = np.asarray(values)
    kind = a.dtype.kind
    vtk_type = _VTK_TYPES[kind]
    comps = a.shape[1] if a.ndim == 2 else 1
    # tolist() makes the Python floats/ints in one C pass; repr is the shortest exact form
    if kind == "f":
        text = " ".join(map(repr, a.astype(np.float64).ravel().tolist()))
    else:
        text = " ".join(map(str, a.astype(np.int64).ravel().tolist()))
    name_attr = f" Name={quoteattr(name)}" if name else ""
    return (
        f'{indent}<DataArray type="{vtk_type}"{name_attr} NumberOfComponents="{comps}" format="ascii">'
        f"{text}</DataArray>\n"
    )


def write_vtp(path: str | Path, frame: Frame) -> Path:
    """One time step as a VTK XML PolyData file (ASCII, float64: exact round trip)."""
    _check([frame])
    path = Path(path)
    n = frame.count
    vectors = [k for k, a in frame.arrays.items() if np.asarray(a).ndim == 2]
    scalars = [k for k, a in frame.arrays.items() if np.asarray(a).ndim == 1]
    attrs = (f" Scalars={quoteattr(scalars[0])}" if scalars else "") + (
        f" Vectors={quoteattr(vectors[0])}" if vectors else ""
    )
    out = [
        '<?xml version="1.0"?>\n',
        '<VTKFile type="PolyData" version="1.0" byte_order="LittleEndian" header_type="UInt64">\n',
        "  <PolyData>\n",
        "    <FieldData>\n",
        f'      <DataArray type="Float64" Name="TimeValue" NumberOfTuples="1" format="ascii">'
        f"{repr(float(frame.t))}</DataArray>\n",
        "    </FieldData>\n",
        f'    <Piece NumberOfPoints="{n}" NumberOfVerts="{n}" NumberOfLines="0" NumberOfStrips="0" '
        f'NumberOfPolys="0">\n',
        f"      <PointData{attrs}>\n",
    ]
    out += [_data_array(k, a, "        ") for k, a in frame.arrays.items()]
    out += [
        "      </PointData>\n",
        "      <Points>\n",
        _data_array(None, np.asarray(frame.positions, np.float64).reshape(-1, 3), "        "),
        "      </Points>\n",
        "      <Verts>\n",
        _data_array("connectivity", np.arange(n, dtype=np.int64), "        "),
        _data_array("offsets", np.arange(1, n + 1, dtype=np.int64), "        "),
        "      </Verts>\n",
        "    </Piece>\n",
        "  </PolyData>\n",
        "</VTKFile>\n",
    ]
    path.write_text("".join(out))
    return path


def write_pvd(path: str | Path, frames: list[Frame]) -> Path:
    """A ``.pvd`` time series: ``<stem>_vtp/<k>.vtp`` per frame beside it."""
    _check(frames)
    path = Path(path)
    folder = path.with_name(path.stem + "_vtp")
    folder.mkdir(parents=True, exist_ok=True)
    lines = [
        '<?xml version="1.0"?>\n',
        '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">\n',
        "  <Collection>\n",
    ]
    for k, fr in enumerate(frames):
        name = f"{k:06d}.vtp"
        write_vtp(folder / name, fr)
        rel = f"{folder.name}/{name}"
        lines.append(
            f'    <DataSet timestep="{repr(float(fr.t))}" group="" part="0" file={quoteattr(rel)}/>\n'
        )
    lines += ["  </Collection>\n", "</VTKFile>\n"]
    path.write_text("".join(lines))
    return path


SUFFIXES = (".vtkhdf", ".hdf", ".pvd", ".vtp")


def write(path: str | Path, frames: list[Frame]) -> list[Path]:
    """Write ``frames`` in the format the suffix of ``path`` names; returns what was written."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix in (".vtkhdf", ".hdf"):
        return [write_vtkhdf(path, frames)]
    if suffix == ".pvd":
        return [write_pvd(path, frames)]
    if suffix == ".vtp":
        return [write_vtp(path, frames[-1])]
    raise ValueError(
        f"{path}: allowed suffixes: .vtkhdf (VTKHDF, ParaView 5.12+), .pvd (a .vtp time "
        f"series, any ParaView), .vtp (the final state)"
    )


# ---------------------------------------------------------------- frames from the project's results


def per_particle(scene) -> tuple[np.ndarray, np.ndarray]:
    """(radius (N,) in m, charge (N,) in C) of every particle of a scene, by id."""
    p = scene.particles
    n = p.count if p.generator == "rsa-sphere" else len(p.positions)
    radius = np.asarray(p.radii, float) if p.radii else np.full(n, p.radius)
    charge = np.asarray(p.charges, float) if p.charges else np.full(n, p.charge)
    return radius, charge


def _frame(scene, t: float, positions, ids=None, velocities=None, radius=None, charge=None) -> Frame:
    from .fom import deposited_mask

    positions = np.asarray(positions, np.float64).reshape(-1, 3)
    r_all, q_all = per_particle(scene)
    if ids is not None:
        ids = np.asarray(ids, np.int64)
        radius = r_all[ids] if radius is None else radius
        charge = q_all[ids] if charge is None else charge
    arrays = {"radius": np.asarray(radius, np.float64), "charge": np.asarray(charge, np.float64)}
    wall = scene.wall
    if wall is not None:
        skin = scene.contact.skin if scene.contact is not None else 1e-3
        arrays["deposited"] = deposited_mask(
            positions, arrays["radius"], wall.x, wall.facing, max(skin, 1e-3)
        ).astype(np.uint8)
        arrays["wall_distance"] = wall.facing * (positions[:, 0] - wall.x)
    if velocities is not None:
        arrays["velocity"] = np.asarray(velocities, np.float64).reshape(-1, 3)
    if ids is not None:
        arrays["id"] = ids
    return Frame(t=float(t), positions=positions, arrays=arrays)


def frames_from_result(result) -> list[Frame]:
    """The snapshots of a solver ``RunResult`` and its final state (the last frame)."""
    scene = result.scene
    frames = [_frame(scene, t, pos, ids, vel) for t, ids, pos, vel in result.snapshots]
    if not frames or frames[-1].t < result.t:
        frames.append(
            _frame(scene, result.t, result.positions, result.ids, result.velocities, radius=result.radii)
        )
    return frames


def frames_from_run_file(path: str | Path) -> list[Frame]:
    """The snapshots and the final state of a ``python -m solver run --out`` file."""
    from .scene import scene_from_toml

    with h5py.File(path, "r") as f:
        scene = scene_from_toml(f.attrs["scene_toml"])
        frames = []
        snaps = f["snapshots"]
        for key in sorted(snaps):
            g = snaps[key]
            frames.append(
                _frame(scene, float(g.attrs["t"]), g["positions"][()], g["ids"][()], g["velocities"][()])
            )
        fin = f["final"]
        t = float(f.attrs["t"])
        if not frames or frames[-1].t < t:
            frames.append(
                _frame(
                    scene,
                    t,
                    fin["positions"][()],
                    fin["ids"][()],
                    fin["velocities"][()],
                    radius=fin["radii"][()],
                )
            )
    return frames
