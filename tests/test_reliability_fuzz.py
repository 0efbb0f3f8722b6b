"""Fuzz: hundreds of malformed scene files, sweep files, ``--set`` values and options.

Every case must be refused with exit status 2 and exactly one line on stderr starting with
``error:`` that names the file (for file input) and the key or value at fault, with no
traceback, and without creating or changing any file (names, sizes, mtimes and SHA-256 of
the whole folder are compared before and after each case).

The scene keys come from the scene's own dataclasses (``solver.scene.TABLES``), so a new
key is fuzzed without editing this file. The cases run in one subprocess that calls the
real command-line entry points (``solver.cli.main``, ``sweep.cli.main``) in turn, so that
hundreds of cases take seconds; ``tests/test_reliability_cli.py`` and
``tests/test_reliability_sweep.py`` check the same refusals through real processes and
``mpiexec -n 2``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

NAN, INF = math.nan, math.inf


# ---------------------------------------------------------------- a small TOML writer


def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(v)


def toml_doc(data: dict) -> str:
    lines = [f"{json.dumps(k)} = {toml_value(v)}" for k, v in data.items() if not isinstance(v, dict)]
    for k, v in data.items():
        if isinstance(v, dict):
            lines.append(f"\n[{json.dumps(k)}]")
            lines += [f"{json.dumps(kk)} = {toml_value(vv)}" for kk, vv in v.items()]
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------- the cases


def _bad_values(name: str, default):
    """(value, label) pairs that no key of this type accepts."""
    if isinstance(default, bool):
        return [("yes", "string for bool"), (1, "number for bool")]
    if isinstance(default, int):
        return [(1.5, "float for int"), ("x", "string for int"), ([1], "list for int")]
    if isinstance(default, float) or default is None:
        out = [("x", "string for number"), (NAN, "nan"), ([1.0], "list for number")]
        if name != "v_star":
            out.append((INF, "inf"))
        return out
    if isinstance(default, str):
        return [(5, "number for string"), ([], "list for string")]
    if isinstance(default, tuple):
        if name in ("velocity", "center", "E", "B"):
            return [
                ([1.0, 2.0], "short vector"),
                ([NAN, 0.0, 0.0], "nan in vector"),
                ("x", "string for vector"),
                ([INF, 0.0, 0.0], "inf in vector"),
            ]
        if name in ("positions", "velocities"):
            return [("x", "string for vectors"), ([[1.0, 2.0]], "short vector in list")]
        if name in ("radii", "charges"):
            return [("x", "string for numbers"), ([NAN], "nan in list")]
        if name == "pairs":
            return [("x", "string for pairs"), ([[0]], "short pair")]
        if name == "trace":
            return [("x", "string for indices"), ([1.5], "float index")]
    return [("x", "string")]


#: range violations, (key, value): each is refused by the validator for the base scene
RANGE = [
    ("duration", 0.0),
    ("duration", -1.0),
    ("seed", -1),
    ("particles.radius", 0.0),
    ("particles.radius", -0.05),
    ("particles.density", 0.0),
    ("particles.density", -1.0),
    ("particles.generator", "grid"),
    ("contact.restitution", 1.5),
    ("contact.restitution", -0.1),
    ("contact.restitution_min", 2.0),
    ("contact.v_star", 0.0),
    ("contact.v_star", -1.0),
    ("contact.law", "linear"),
    ("contact.friction_static", -1.0),
    ("contact.friction_dynamic", 0.5),
    ("contact.skin", -0.1),
    ("contact.max_passes", 0),
    ("contact.solver", "magic"),
    ("contact.rule", "none"),
    ("contact.model", "jelly"),
    ("contact.relaxation", 0.0),
    ("contact.gamma", 1.0),
    ("integrator.method", "rk4"),
    ("integrator.phi", 1.5),
    ("integrator.phi", -0.5),
    ("integrator.dt0", 0.0),
    ("integrator.dt0", -0.001),
    ("integrator.dt_max", 0.0),
    ("integrator.tol", 0.0),
    ("integrator.k_desired", 1),
    ("integrator.max_iterations", 0),
    ("integrator.reject_shrink", 1.0),
    ("integrator.growth_max", 0.5),
    ("output.ledger_every", 0),
    ("output.snapshot_every", -1),
    ("output.d_tar", 0.0),
    ("output.trace", [5]),
    ("budget.wall_time", -1.0),
    ("budget.max_steps", -1),
    ("analysis", "everything"),
    ("wall.window", 0.0),
    ("wall.facing", 0),
    ("wall.penalty_exponent", 0.5),
    ("wall.penalty_stiffness", -1.0),
    ("near_field.alpha1", -1.0),
    ("particles.count", 7),
]


def _scene_keys():
    from solver.scene import TABLES, TOP_KEYS
    from solver.scene.tables import _TOP_DEFAULTS

    for key in TOP_KEYS:
        yield key, key, _TOP_DEFAULTS[key]
    for table, cls in TABLES.items():
        for f in dataclasses.fields(cls):
            default = f.default if f.default is not dataclasses.MISSING else None
            yield f"{table}.{f.name}", f.name, default


def _set(data: dict, key: str, value) -> dict:
    import copy

    out = copy.deepcopy(data)
    parts = key.split(".")
    node = out
    for part in parts[:-1]:
        node = node.setdefault(part, {})
    node[parts[-1]] = value
    return out


SWEEP_HEAD = {"name": "fuzz", "base": "cluster-impact", "replicas": 1}
SWEEP_OVER = {"particles.count": 20, "particles.sphere_radius": 0.4, "duration": 0.01}


def _sweep(head=None, overrides=None, grid=None, points=None, drop=()) -> dict:
    axes = set(grid or {}) | {k for p in points or [] if isinstance(p, dict) for k in p}
    kept = {k: v for k, v in SWEEP_OVER.items() if k not in axes}  # an axis on an override is another case
    data = {"sweep": {**SWEEP_HEAD, **(head or {})}, "overrides": {**kept, **(overrides or {})}}
    for key in drop:
        data["sweep"].pop(key, None)
    if points is not None:
        data["points"] = points
    else:
        data["grid"] = grid if grid is not None else {"E": [0, 1000]}
    return data


def _sweep_text(data: dict) -> str:
    points = data.get("points", [])
    tables = all(isinstance(p, dict) for p in points)
    text = toml_doc({k: v for k, v in data.items() if k != "points" or not tables})
    for p in points if tables else []:
        text += "\n[[points]]\n" + "".join(f"{json.dumps(k)} = {toml_value(v)}\n" for k, v in p.items())
    return text


def build_cases(folder: Path) -> list[dict]:
    """Write the case files into ``folder`` and return the cases (prog, argv, expected words)."""
    from solver.scene import read_scene_dict

    base = read_scene_dict("head-on")
    cases: list[dict] = []

    def add(prog, argv, expect, label, file=None, text=None, raw=None):
        if file is not None:
            path = folder / file
            if raw is not None:
                path.write_bytes(raw)
            elif text is not None:
                path.write_text(text)
        cases.append({"id": f"{len(cases):03d} {prog} {label}", "prog": prog, "argv": argv, "expect": expect})

    # --- scene files: every key with every wrong type, NaN, inf; range violations
    for key, name, default in _scene_keys():
        for value, what in _bad_values(name, default):
            file = f"scene-{len(cases):03d}.toml"
            add(
                "solver",
                ["run", file],
                [file, key],
                f"file {key} {what}",
                file,
                toml_doc(_set(base, key, value)),
            )
    for key, value in RANGE:
        file = f"scene-{len(cases):03d}.toml"
        add(
            "solver",
            ["run", file],
            [file, key],
            f"file {key} = {value!r}",
            file,
            toml_doc(_set(base, key, value)),
        )
    cluster = read_scene_dict("cluster-impact")
    for key, value in [
        ("particles.count", 10**12),
        ("particles.count", 0),
        ("particles.sphere_radius", 0.01),
        ("particles.max_attempts", 0),
        ("field.E_from_x", NAN),
        ("particles.count", 1e10),
    ]:
        file = f"scene-{len(cases):03d}.toml"
        add(
            "solver",
            ["run", file],
            [file, "particles" if key == "particles.count" else key],
            f"cluster file {key} = {value!r}",
            file,
            toml_doc(_set(cluster, key, value)),
        )
    # conflicting or inconsistent keys
    for label, data, key in [
        (
            "rsa with positions",
            _set(cluster, "particles.positions", [[0.0, 0.0, 0.0]]),
            "particles.positions",
        ),
        ("list count mismatch", _set(base, "particles.count", 3), "particles.count"),
        ("velocities length", _set(base, "particles.velocities", [[1.0, 0.0, 0.0]]), "particles.velocities"),
        (
            "overlapping list",
            _set(base, "particles.positions", [[0.0, 0, 0], [0.01, 0, 0]]),
            "particles.positions",
        ),
        (
            "spring pair out of range",
            _set(base, "spring", {"pairs": [[0, 5]], "stiffness": 1.0}),
            "spring.pairs",
        ),
        ("spring pair self", _set(base, "spring", {"pairs": [[1, 1]], "stiffness": 1.0}), "spring.pairs"),
        (
            "dt0 above dt_max",
            _set(_set(base, "integrator.dt0", 0.1), "integrator.dt_max", 0.01),
            "integrator.dt0",
        ),
        (
            "verlet with B",
            _set(_set(base, "integrator.method", "verlet"), "field.B", [0.0, 1.0, 0.0]),
            "integrator.method",
        ),
        ("respa without soft", _set(base, "integrator.method", "respa"), "integrator.method"),
        ("soft without respa", _set(base, "contact.model", "soft"), "integrator.method"),
        ("unknown top key", {**base, "colour": "red"}, "colour"),
        ("unknown table key", _set(base, "contact.bounciness", 1.0), "contact.bounciness"),
        ("table as value", {**base, "contact": 5}, "contact"),
        ("sweep file as scene", {"sweep": {"base": "head-on"}, "grid": {"E": [1]}}, "sweep"),
    ]:
        file = f"scene-{len(cases):03d}.toml"
        add("solver", ["run", file], [file, key], f"file {label}", file, toml_doc(data))
    # syntax, encoding, not a file
    for label, raw in [
        ("unclosed table", b"[particles\ncount = 3\n"),
        ("missing value", b"duration = \n"),
        ("duplicate key", b"duration = 1.0\nduration = 2.0\n"),
        ("bad number", b"duration = 1.0.0\n"),
        ("unterminated string", b'name = "abc\n'),
        ("bad escape", b'name = "\\q"\n'),
        ("binary", bytes(range(256)) * 4),
        ("latin-1", 'name = "caf\xe9"\n'.encode("latin-1")),
        ("nul bytes", b"duration = 1.0\x00\n"),
        ("empty", b""),
    ]:
        file = f"scene-{len(cases):03d}.toml"
        add("solver", ["run", file], [file], f"file {label}", file, raw=raw)
    (folder / "adir").mkdir()
    add("solver", ["run", "adir"], ["adir", "directory"], "scene is a directory")
    add("solver", ["run", "missing.toml"], ["missing.toml"], "scene file missing")
    add("solver", ["run", "no-such-preset"], ["no-such-preset"], "unknown preset")

    # --- --set values on a preset: every key with a wrong type, NaN, inf; ranges; malformed
    for key, name, default in _scene_keys():
        for value, what in _bad_values(name, default)[:2]:
            add(
                "solver",
                ["run", "head-on", "--set", f"{key}={toml_value(value)}"],
                [key],
                f"--set {key} {what}",
            )
    for key, value in RANGE[::2]:
        add(
            "solver",
            ["run", "head-on", "--set", f"{key}={toml_value(value)}"],
            [key],
            f"--set {key}={value!r}",
        )
    for item, word in [
        ("garbage", "garbage"),
        ("=3", "'=3'"),
        ("field.E=", "field.E"),
        ("nosuch.key=1", "nosuch.key"),
        ("particles.count=1e10", "particles.count"),
        ("particles..count=1", "particles..count"),
        ("particles.count.x=1", "particles.count"),
        ("particles.count=100000000000000", "particles"),
    ]:
        add("solver", ["run", "cluster-impact", "--set", item], [word], f"--set {item}")
    add("solver", ["run", "head-on", "--setting", "nosuch"], ["nosuch"], "unknown setting")
    # solver show / --out targets
    (folder / "notes.txt").write_text("not a result\n")
    add("solver", ["show", "notes.txt"], ["notes.txt"], "show a text file")
    add("solver", ["show", "adir"], ["adir"], "show a directory")
    add("solver", ["show", f"scene-{0:03d}.toml"], ["scene-000.toml"], "show a scene file")
    (folder / "trunc.h5").write_bytes(b"\x89HDF\r\n\x1a\n" + bytes(600))
    add("solver", ["show", "trunc.h5"], ["trunc.h5"], "show a truncated HDF5 file")
    add(
        "solver",
        ["run", "head-on", "--out", "notes.txt"],
        ["notes.txt", "--force"],
        "--out existing text file",
    )
    add("solver", ["run", "head-on", "--out", "adir"], ["adir", "directory"], "--out a directory")
    add("solver", ["run", "head-on", "--out", "nodir/x.h5"], ["nodir"], "--out missing folder")
    add(
        "solver",
        ["run", f"scene-{0:03d}.toml", "--out", "scene-000.toml", "--force"],
        ["scene-000.toml"],
        "--out the scene file itself",
    )

    # --- sweep files
    sweep_cases = []
    for key, values in {
        "name": [5, [1]],
        "description": [3],
        "base": [5, [], "", ".", "adir", "no-such-scene", "binary.bin"],
        "replicas": ["2", 2.5, 0, -1, True, 1_000_000_000],
        "E_direction": [[0, 0, 0], [NAN, 0, 0], [INF, 0, 0], "x", [1, 2], [True, 0, 0]],
        "B_direction": [[0, 0, 0], [0, NAN, 0], "x"],
        "point_wall_time": [-1, NAN, INF, "x", True],
        "point_max_steps": [-1, 1.5, "x"],
        "bogus": [1],
    }.items():
        for value in values:
            sweep_cases.append((f"sweep.{key} = {value!r}", _sweep(head={key: value}), f"sweep.{key}"))
    for value in [[], [-1], [1.5], "x", [1, 1], [2**64], [2**63], [True]]:
        sweep_cases.append(
            (f"sweep.seeds = {value!r}", _sweep(head={"seeds": value}, drop=("replicas",)), "sweep.seeds")
        )
    sweep_cases.append(("seeds and replicas", _sweep(head={"seeds": [1, 2]}), "sweep.seeds"))
    sweep_cases.append(("no base", _sweep(drop=("base",)), "sweep.base"))
    for key, value in [
        ("duration", -1.0),
        ("duration", NAN),
        ("particles.count", "many"),
        ("foo.bar", 1),
        ("particles.count", 10**12),
        ("contact.friction_dynamic", 0.9),
        ("colour", 1),
    ]:
        sweep_cases.append(
            (f"overrides {key} = {value!r}", _sweep(overrides={key: value}), key.split(".")[0])
        )
    for axis, values in [
        ("E", ["big"]),
        ("E", [NAN]),
        ("E", [INF]),
        ("E", [[1, 2]]),
        ("E", [[NAN, 0, 0]]),
        ("E", [True]),
        ("E", 5),
        ("E", []),
        ("B", ["x"]),
        ("B", [[0, INF, 0]]),
        ("restitution", [1.5]),
        ("restitution", [-0.1]),
        ("restitution", [{"e0": "x"}]),
        ("restitution", [{"e0": 0.5, "v_star": "fast"}]),
        ("restitution", [{"e0": 0.5, "foo": 1}]),
        ("restitution", [{"e_min": 0.2}]),
        ("restitution", ["x"]),
        ("restitution", [NAN]),
        ("restitution", [{"e0": NAN}]),
        ("restitution", [{"e0": 0.5, "e_min": 2.0}]),
        ("foo", [1]),
        ("seed", [1]),
        ("contact.restitution", [2.0]),
        ("particles.count", [0]),
        ("particles.count", [10**12]),
        ("duration", [NAN]),
        ("E", [1000, 1000]),
    ]:
        sweep_cases.append((f"grid {axis} = {values!r}", _sweep(grid={axis: values}), axis))
    for label, data, words in [
        ("E and field.E", _sweep(grid={"E": [1000], "field.E": [[0, 0, 0]]}), ["grid.E", "grid.field.E"]),
        (
            "restitution and contact.restitution",
            _sweep(grid={"restitution": [0.8], "contact.restitution": [0.3]}),
            ["grid.restitution", "grid.contact.restitution"],
        ),
        (
            "restitution axis and override",
            _sweep(overrides={"contact.v_star": 5.0}, grid={"restitution": [0.5]}),
            ["grid.restitution", "overrides.contact.v_star"],
        ),
        (
            "E axis and field override",
            _sweep(overrides={"field.E": [1, 0, 0]}),
            ["grid.E", "overrides.field.E"],
        ),
        (
            "E axis and field table override",
            _sweep(overrides={"field": {"E": [1, 0, 0]}}),
            ["grid.E", "overrides.field"],
        ),
        (
            "wall time and budget override",
            _sweep(head={"point_wall_time": 5}, overrides={"budget.wall_time": 1.0}),
            ["sweep.point_wall_time", "overrides.budget.wall_time"],
        ),
        (
            "seeds and seed override",
            _sweep(head={"seeds": [1, 2]}, overrides={"seed": 3}, drop=("replicas",)),
            ["sweep.seeds", "overrides.seed"],
        ),
        (
            "points E and field.E",
            _sweep(points=[{"E": 1000}, {"field.E": [0, 0, 0]}]),
            ["points.E", "points.field.E"],
        ),
        ("points bad value", _sweep(points=[{"E": 1000}, {"E": "x"}]), ["points.E"]),
        ("grid and points", {**_sweep(), "points": [{"E": 1}]}, ["exactly one"]),
        ("points not tables", {k: v for k, v in _sweep(points=[1, 2]).items()}, ["points"]),
        ("points empty", _sweep(points=[]), ["points"]),
    ]:
        sweep_cases.append((label, data, words))
    (folder / "binary.bin").write_bytes(bytes(range(256)))
    for label, data, words in sweep_cases:
        file = f"sweep-{len(cases):03d}.toml"
        words = words if isinstance(words, list) else [words]
        add(
            "sweep",
            ["run", file, "--out", "out.h5"],
            [file, *words],
            f"file {label}",
            file,
            _sweep_text(data),
        )
    for label, raw in [
        ("unclosed table", b"[sweep\n"),
        ("binary", bytes(range(256)) * 4),
        ("latin-1", '[sweep]\nname = "caf\xe9"\n'.encode("latin-1")),
        ("empty", b""),
        ("unknown table", b"[sweep]\nbase = 'head-on'\n[nonsense]\n"),
        ("duplicate table", b"[sweep]\nbase = 'head-on'\n[sweep]\n"),
        ("scene file", None),
    ]:
        file = f"sweep-{len(cases):03d}.toml"
        if raw is None:
            raw = toml_doc(base).encode()
        add("sweep", ["run", file, "--out", "out.h5"], [file], f"file {label}", file, raw=raw)
    add("sweep", ["run", "adir", "--out", "out.h5"], ["adir", "directory"], "sweep file is a directory")
    add("sweep", ["run", "missing.toml", "--out", "out.h5"], ["missing.toml"], "sweep file missing")
    good = f"sweep-{len(cases):03d}.toml"
    (folder / good).write_text(_sweep_text(_sweep()))
    for option, value in [
        ("--flush-interval", "nan"),
        ("--flush-interval", "inf"),
        ("--flush-interval", "-1"),
        ("--grace", "nan"),
        ("--grace", "-5"),
        ("--grace", "inf"),
        ("--threads", "0"),
        ("--progress-every", "0"),
        ("--progress-every", "nan"),
        ("--threads", "many"),
    ]:
        add("sweep", ["run", good, "--out", "out.h5", option, value], [option], f"option {option} {value}")
    add("sweep", ["run", good, "--out", "adir"], ["adir", "directory"], "--out a directory")
    add("sweep", ["run", good, "--out", "nodir/r.h5"], ["nodir"], "--out missing folder")
    add("sweep", ["run", good, "--out", "notes.txt"], ["notes.txt", "not an HDF5 file"], "--out a text file")
    add("sweep", ["run", good, "--out", "trunc.h5"], ["trunc.h5"], "--out a truncated HDF5 file")
    return cases


# ---------------------------------------------------------------- the driver (a subprocess)


def snapshot(folder: Path, digests: bool = True) -> dict:
    """Every path under ``folder``: size, mtime (ns), inode and (``digests``) SHA-256."""
    out = {}
    for path in sorted(folder.rglob("*")):
        st = path.lstat()
        digest = hashlib.sha256(path.read_bytes()).hexdigest() if digests and path.is_file() else ""
        out[str(path.relative_to(folder))] = [st.st_size, st.st_mtime_ns, st.st_ino, digest]
    return out


def drive(folder: Path, cases: list[dict]) -> dict:
    """Run the cases; per case what it printed and which paths it created or touched
    (stat snapshots), and for the whole run which files changed content (SHA-256)."""
    import contextlib
    import io
    import traceback

    from solver.cli import main as solver_main
    from sweep.cli import main as sweep_main

    os.chdir(folder)
    results = []
    first = snapshot(folder)
    for case in cases:
        before = snapshot(folder, digests=False)
        err, out = io.StringIO(), io.StringIO()
        escaped = None
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
            try:
                code = (solver_main if case["prog"] == "solver" else sweep_main)(case["argv"])
            except SystemExit as exc:
                code = exc.code
            except BaseException:  # noqa: BLE001 - what the test is looking for
                escaped = traceback.format_exc()
                code = None
        after = snapshot(folder, digests=False)
        changed = sorted(k for k in set(before) | set(after) if before.get(k) != after.get(k))
        results.append(
            {
                **case,
                "code": code,
                "stderr": err.getvalue(),
                "stdout": out.getvalue(),
                "escaped": escaped,
                "changed": changed,
            }
        )
    last = snapshot(folder)
    content = sorted(k for k in set(first) | set(last) if first.get(k) != last.get(k))
    return {"results": results, "content_changed": content}


if __name__ == "__main__" and len(sys.argv) == 3:
    sys.path.insert(0, str(ROOT))
    where = Path(sys.argv[1])
    Path(sys.argv[2]).write_text(json.dumps(drive(where, json.loads(Path(sys.argv[2]).read_text()))))
    sys.exit(0)


# ---------------------------------------------------------------- the tests


def _cases():
    import atexit
    import shutil
    import tempfile

    global CASES_DIR
    CASES_DIR = Path(tempfile.mkdtemp(prefix="fuzz-cases-")) / "cases"
    CASES_DIR.mkdir()
    atexit.register(shutil.rmtree, CASES_DIR.parent, ignore_errors=True)
    return build_cases(CASES_DIR)


CASES_DIR: Path
CASES = _cases()


@pytest.fixture(scope="module")
def outcomes():
    from sweep_common import ENV

    spec = CASES_DIR / ".." / f"{CASES_DIR.name}.json"
    spec.write_text(json.dumps(CASES))
    proc = subprocess.run(
        [sys.executable, __file__, str(CASES_DIR), str(spec)],
        env=ENV,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(spec.read_text())


def test_no_file_content_changed(outcomes):
    assert outcomes["content_changed"] == []


def test_enough_cases():
    kinds = {"scene file": 0, "sweep file": 0, "--set": 0}
    for case in CASES:
        if case["prog"] == "solver" and "--set" in case["argv"]:
            kinds["--set"] += 1
        elif case["prog"] == "solver" and case["argv"][1].startswith("scene-"):
            kinds["scene file"] += 1
        elif case["prog"] == "sweep" and case["argv"][1].startswith("sweep-"):
            kinds["sweep file"] += 1
    assert len(CASES) >= 300 and all(n >= 100 for n in kinds.values()), kinds


@pytest.mark.parametrize("case_id", [c["id"] for c in CASES])
def test_refused_with_one_line(outcomes, case_id):
    r = next(x for x in outcomes["results"] if x["id"] == case_id)
    assert r["escaped"] is None, r["escaped"]
    assert r["code"] == 2, (r["code"], r["stderr"])
    lines = r["stderr"].splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), r["stderr"]
    assert "Traceback" not in r["stderr"]
    for word in r["expect"]:
        assert word in lines[0], (word, lines[0])
    assert r["stdout"] == ""
    assert r["changed"] == [], r["changed"]
