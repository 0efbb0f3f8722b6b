"""docs/model.md §8.3: a charge in uniform E and B (3D, E not perpendicular to B).

With b = B/|B|, omega = q|B|/m, v_d = E x B/|B|^2 and u0 the part of v0 - v_d normal to b:
r(t) = r0 + v_d t + (v0.b t + q (E.b) t^2/(2m)) b + (u0 sin wt + (u0 x b)(1 - cos wt))/omega.
Units: m, s; E in N/C, B in T, q in C, m = 1.0472 kg.

Two scenes: the ``gyration`` preset (q = 1, E = (100, 0, 30), B = (0, 0, 100), v0 =
(5, 0, 0)) and an oblique one with negative charge (q = -1, B = (0, 60, 80), E = (50, -20,
80), v0 = (3, -2, 1): omega < 0, E.b != 0), each over one gyration period (quick) or
three (full). Fixed-phi (phi = 1/2, iterated to tol 1e-14) and Boris at a fine fixed step.

Tolerance: relative position error max_t |r - r_exact| / max_t |r_exact - r0| <= 1e-8
(the issue's bound). Both schemes are second order with phase error ~ (omega dt)^2/12 per
radian, so 1e-8 needs omega dt ~ 1e-4 (6e4-1e5 steps per turn); the step is chosen for
that. REBOUND (IAS15) integrates the same ODE as the third column.
"""

from __future__ import annotations

import math

import numpy as np

from .. import exact
from .. import rebound_check as rb
from ..common import MASS, CaseResult, row, run_scene

TOL = 1e-8
WHY = (
    "issue bound 1e-8; second-order phase error ~ turns * 2 pi (omega dt)^2/12 sets the step "
    "(omega dt 1e-4 to 6e-5)"
)
SCENES = {
    "preset (q=1, E=(100,0,30), B=(0,0,100))": {
        "charge": 1.0,
        "E": [100.0, 0.0, 30.0],
        "B": [0.0, 0.0, 100.0],
        "v0": [5.0, 0.0, 0.0],
    },
    "oblique (q=-1, E=(50,-20,80), B=(0,60,80))": {
        "charge": -1.0,
        "E": [50.0, -20.0, 80.0],
        "B": [0.0, 60.0, 80.0],
        "v0": [3.0, -2.0, 1.0],
    },
}
#: omega dt of the fine step, per method (second order: error ~ turns (omega dt)^2), quick / full
OMEGA_DT = {True: {"fixed-phi": 1e-4, "boris": 1.5e-4}, False: {"fixed-phi": 6e-5, "boris": 9e-5}}


def settings(sc: dict, method: str, dt: float, duration: float, tol: float = 1e-14) -> dict:
    return {
        "particles.charges": [sc["charge"]],
        "particles.velocities": [sc["v0"]],
        "particles.positions": [[0.0, 0.0, 0.0]],
        "field.E": sc["E"],
        "field.B": sc["B"],
        "integrator.method": method,
        "integrator.dt0": dt,
        "integrator.dt_max": dt,
        "integrator.tol": tol,
        "duration": duration,
    }


def errors(tr: np.ndarray, sc: dict) -> dict:
    """Relative position error and the error at the end, against the closed form."""
    t = tr[:, 0]
    r_ex, v_ex = exact.gyration(t, tr[0, 1:4], tr[0, 4:7], sc["charge"], MASS, sc["E"], sc["B"])
    err = np.linalg.norm(tr[:, 1:4] - r_ex, axis=1)
    extent = float(np.max(np.linalg.norm(r_ex - r_ex[0], axis=1)))
    return {
        "relative": float(err.max() / extent),
        "final_relative": float(err[-1] / extent),
        "extent": extent,
    }


def omega_of(sc: dict) -> float:
    return abs(sc["charge"]) * float(np.linalg.norm(sc["B"])) / MASS


def run(quick: bool = True, overrides: dict | None = None) -> CaseResult:
    cr = CaseResult("gyration", "Gyration in uniform E and B (3D)", "8.3")
    turns = 1 if quick else 3
    for label, sc in SCENES.items():
        omega = omega_of(sc)
        duration = turns * 2.0 * math.pi / omega
        times = None
        rb_err = None
        for method, x in OMEGA_DT[quick].items():
            dt = x / omega
            res = run_scene("gyration", settings(sc, method, dt, duration), overrides)
            tr = res.traces[0]
            if times is None:
                times = tr[:, 0]
                # REBOUND at 200 of the solver's sample times (all would be slow and add nothing)
                pick = np.unique(np.linspace(0, len(times) - 1, 200).astype(int))
                g = rb.gyration([0, 0, 0], sc["v0"], sc["charge"], MASS, sc["E"], sc["B"], times[pick])
                r_ex, _ = exact.gyration(
                    times[pick], [0, 0, 0], sc["v0"], sc["charge"], MASS, sc["E"], sc["B"]
                )
                extent = float(np.max(np.linalg.norm(r_ex - r_ex[0], axis=1)))
                rb_err = float(np.max(np.linalg.norm(g["r"] - r_ex, axis=1)) / extent)
            e = errors(tr, sc) if res.status == "done" else {"relative": math.inf}
            cr.rows.append(
                row(
                    f"gyration {label}, {method} dt={dt:.3g} s: relative position error",
                    0.0,
                    e["relative"],
                    TOL,
                    kind="bound",
                    justification=WHY,
                    section="8.3",
                    rebound=rb_err,
                    rebound_error=rb_err,
                    extra={
                        "omega_dt": x,
                        "steps": res.steps["accepted"],
                        "status": res.status,
                        "wall_time_s": res.wall_time_s,
                        "turns": turns,
                    },
                )
            )
    cr.notes.append("REBOUND column: IAS15's relative position error at 200 of the solver's sample times.")
    return cr
