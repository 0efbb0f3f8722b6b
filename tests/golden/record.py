"""The golden record of the solver: results frozen so that a change of results is seen.

``python -m tests.golden.record --write`` runs every case below and stores, per case,
the figures of merit (both populations), the step statistics, the final positions and
velocities and the energy ledger in ``tests/golden/golden.npz``; ``tests/test_golden.py``
runs the same cases and compares. ``golden-before.npz`` is the record made before the
solver restructure; the rows a later fix changed on purpose are named, with the fix,
in ``INTENDED_CHANGES`` of the test. Re-record ``golden.npz`` only with a commit that
says which results changed and why.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

import solver

HERE = Path(__file__).resolve().parent
GOLDEN = HERE / "golden.npz"
#: the record frozen before the solver restructure (issue 8), at commit 1f8942f's parent
BEFORE = HERE / "golden-before.npz"

#: the impulse model, which the cluster rows froze (the preset's default is soft contacts since)
_IMPULSE = solver.load_setting("impulse")
_CLUSTER_200 = {
    **_IMPULSE,
    "particles.count": 200,
    "particles.sphere_radius": 0.6,
    "duration": 0.3,
    "output.d_tar": 1.2,
}
_PAPER_LITERAL = solver.load_setting("paper-literal")
#: the soft rows froze the preset's first soft default (10 %, t_c/40), the setting ``soft``
_SOFT_10 = solver.load_setting("soft")

#: name -> (preset, overrides)
CASES: dict[str, tuple[str, dict]] = {
    "sliding": ("sliding", {}),
    "spring-pair": ("spring-pair", {}),
    "gyration": ("gyration", {}),
    "head-on": ("head-on", {}),
    "wall-impact": ("wall-impact", {}),
    "stack": ("stack", {}),
    "cluster200-E0": ("cluster-impact", {**_CLUSTER_200, "field.E": [0.0, 0.0, 0.0]}),
    "cluster200-E1000": ("cluster-impact", {**_CLUSTER_200, "field.E": [1000.0, 0.0, 0.0]}),
    "cluster200-E1e4": ("cluster-impact", {**_CLUSTER_200, "field.E": [1.0e4, 0.0, 0.0]}),
    "cluster200-E1e4-B100": (
        "cluster-impact",
        {**_CLUSTER_200, "field.E": [1.0e4, 0.0, 0.0], "field.B": [0.0, 100.0, 0.0], "duration": 0.15},
    ),
    "cluster200-paper-literal": (
        "cluster-impact",
        {**_CLUSTER_200, **_PAPER_LITERAL, "field.E": [1000.0, 0.0, 0.0], "duration": 0.1},
    ),
    "cluster200-single-pass": (
        "cluster-impact",
        {**_CLUSTER_200, "contact.solver": "single-pass", "field.E": [1000.0, 0.0, 0.0], "duration": 0.1},
    ),
    "cluster200-soft-E1000": (
        "cluster-impact",
        {
            **_SOFT_10,
            "particles.count": 200,
            "particles.sphere_radius": 0.6,
            "duration": 0.1,
            "output.d_tar": 1.2,
            "field.E": [1000.0, 0, 0],
        },
    ),
    "cluster200-soft-E1e4-B100": (
        "cluster-impact",
        {
            **_SOFT_10,
            "particles.count": 200,
            "particles.sphere_radius": 0.6,
            "duration": 0.08,
            "output.d_tar": 1.2,
            "field.E": [1.0e4, 0, 0],
            "field.B": [0, 100.0, 0],
        },
    ),
    "head-on-soft": ("head-on", {**solver.load_setting("soft"), "contact.approach_speed": 2.0}),
    "gyration-boris": ("gyration", {"integrator.method": "boris", "integrator.dt0": 0.005}),
    "gyration-euler": ("gyration", {"integrator.method": "euler", "integrator.dt0": 0.001, "duration": 0.05}),
    "gyration-fixed-phi": ("gyration", {"integrator.method": "fixed-phi", "integrator.dt0": 0.005}),
    "spring-pair-verlet": ("spring-pair", {"integrator.method": "verlet", "integrator.dt0": 0.001}),
    "sliding-euler": ("sliding", {"integrator.method": "euler", "integrator.dt0": 0.0005}),
    "stack-fixed-phi1": (
        "stack",
        {"integrator.method": "fixed-phi", "integrator.phi": 1.0, "integrator.dt0": 0.001},
    ),
}

_STEP_KEYS = (
    "accepted",
    "rejected",
    "attempts",
    "iterations",
    "force_evaluations",
    "contacts_max",
    "impacts",
    "contact_passes_max",
    "contact_solves_capped",
    "max_overlap",
    "max_penetration",
    "dt_min",
    "dt_max",
    "dt_median",
)


def run_case(name: str) -> solver.RunResult:
    preset, overrides = CASES[name]
    return solver.run(solver.load_scene(preset, overrides))


def snapshot(result: solver.RunResult) -> dict[str, np.ndarray]:
    """The frozen quantities of one run, as arrays."""
    fom_keys = sorted(k for k, v in result.fom.items() if isinstance(v, (int, float)))
    return {
        "status": np.array(result.status),
        "t": np.array(result.t),
        "fom": np.array([float(result.fom[k]) for k in fom_keys]),
        "fom_deposited": np.array([float(result.fom_deposited[k]) for k in fom_keys]),
        "fom_keys": np.array(fom_keys),
        "steps": np.array([float(result.steps[k]) for k in _STEP_KEYS]),
        "step_keys": np.array(_STEP_KEYS),
        "positions": np.asarray(result.positions, float),
        "velocities": np.asarray(result.velocities, float),
        "ids": np.asarray(result.ids),
        "ledger": np.asarray(result.ledger["rows"], float),
        "dt_series": np.asarray(result.dt_series, float),
    }


def write(path: Path = GOLDEN) -> None:
    arrays = {}
    for name in CASES:
        snap = snapshot(run_case(name))
        for key, value in snap.items():
            arrays[f"{name}/{key}"] = value
        print(f"{name}: status {snap['status']}, {int(snap['steps'][0])} steps", flush=True)
    np.savez_compressed(path, **arrays)
    print(json.dumps({"written": str(path), "cases": len(CASES)}))


def load(path: Path = GOLDEN) -> dict[str, dict[str, np.ndarray]]:
    data = np.load(path)
    out: dict[str, dict[str, np.ndarray]] = {}
    for key in data.files:
        case, field = key.split("/", 1)
        out.setdefault(case, {})[field] = data[key]
    return out


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write", action="store_true", help="run every case and write golden.npz")
    args = parser.parse_args()
    if args.write:
        write()
