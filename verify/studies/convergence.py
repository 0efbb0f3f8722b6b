"""Observed order of accuracy against a fixed step, for every integrator [docs/model.md §4, 5].

Two scenes, each at fixed steps iterated to round-off (tol 1e-14):

* smooth: 27 spheres on a 3 x 3 x 3 lattice 0.6 m apart (no contacts, no wall, no field
  edge) with the near-field law, uniform E = (10, 0, 0) N/C and B = (0, 0, 2) T, 0.2 s.
  Expected orders: 2 for phi = 1/2, Verlet and Boris, 1 for phi = 0 and phi = 1 (Verlet
  runs the same scene with B = 0, against its own reference).
* collisions: a sphere thrown at the wall (from x = 5.5 m at (3, 5, 0) m/s) and pressed
  on it by a uniform E = (100, 0, 0) N/C, with e = 0.5 (constant) and slip friction at
  each bounce (mu_d = 0.1), 0.2 s: two bounces, ending in flight. The paper claims first
  order with collisions (collide, then stream): measured, not assumed.

Error: max over particles of |r_i(T) - r_i^ref(T)| (m). The reference is phi = 1/2 at
dt_min/16, confirmed by one more halving (dt_min/32): their difference must be below 1 %
of the smallest error measured, else the reference is reported as unconfirmed. For the
collision scene each integrator's self-convergence (its own dt_min/16 run as reference)
is reported too: a method that converges to a different limit shows order ~0 against
the common reference but not against itself.
"""

from __future__ import annotations

import numpy as np

from ..cases.ledger import cluster_settings
from ..common import observed_order, plain, run_scene

METHODS = {
    "phi=1/2": ({"integrator.method": "fixed-phi", "integrator.phi": 0.5}, 2.0),
    "phi=0 (euler)": ({"integrator.method": "euler"}, 1.0),
    "phi=1": ({"integrator.method": "fixed-phi", "integrator.phi": 1.0}, 1.0),
    "verlet": ({"integrator.method": "verlet"}, 2.0),
    "boris": ({"integrator.method": "boris"}, 2.0),
}
REFERENCE = {"integrator.method": "fixed-phi", "integrator.phi": 0.5}


def smooth_settings(dt: float, method: dict, magnetic: bool = True) -> dict:
    s = cluster_settings(dt, extra=method)
    s["output.trace"] = []
    s["output.ledger_every"] = 1000
    if not magnetic:
        s["field.B"] = [0.0, 0.0, 0.0]
    return s


def bounce_settings(dt: float, method: dict) -> dict:
    return {
        "particles.positions": [[5.5, 0.0, 0.0]],
        "particles.velocities": [[3.0, 5.0, 0.0]],
        "field.E": [100.0, 0.0, 0.0],
        "contact.law": "constant",
        "contact.restitution": 0.5,
        "contact.friction_static": 0.2,
        "contact.friction_dynamic": 0.1,
        "integrator.dt0": dt,
        "integrator.dt_max": dt,
        "integrator.tol": 1e-14,
        "integrator.max_iterations": 200,
        "duration": 0.2,
        "analysis": "none",
        **method,
    }


SCENES = {
    "smooth": {
        "base": "head-on",
        "settings": smooth_settings,
        "dts_quick": (0.008, 0.004, 0.002, 0.001),
        "dts_full": (0.016, 0.008, 0.004, 0.002, 0.001, 0.0005),
    },
    "collisions": {
        "base": "wall-impact",
        "settings": bounce_settings,
        "dts_quick": (2e-3, 1e-3, 5e-4, 2.5e-4),
        "dts_full": (4e-3, 2e-3, 1e-3, 5e-4, 2.5e-4, 1.25e-4, 6.25e-5),
    },
}


def _positions(base, settings_fn, dt, method, magnetic=True):
    s = settings_fn(dt, method, magnetic) if settings_fn is smooth_settings else settings_fn(dt, method)
    res = run_scene(base, s)
    if res.status != "done":
        return None, res
    return res.positions, res


def scene_study(name: str, quick: bool) -> dict:
    spec = SCENES[name]
    dts = spec["dts_quick"] if quick else spec["dts_full"]
    base, fn = spec["base"], spec["settings"]
    out = {"dts": list(dts), "methods": {}, "references": {}}
    refs = {}
    for magnetic in (True, False) if name == "smooth" else (True,):
        r16, _ = _positions(base, fn, dts[-1] / 16, REFERENCE, magnetic)
        r32, _ = _positions(base, fn, dts[-1] / 32, REFERENCE, magnetic)
        refs[magnetic] = r16
        out["references"]["with_B" if magnetic else "B0"] = {
            "dt": dts[-1] / 16,
            "halving_difference": float(np.max(np.linalg.norm(r16 - r32, axis=1))),
        }
    smallest = {True: np.inf, False: np.inf}
    for label, (method, expected) in METHODS.items():
        magnetic = not (name == "smooth" and label == "verlet")
        ref = refs[magnetic]
        errs, self_pos, times = [], [], []
        for dt in dts:
            pos, res = _positions(base, fn, dt, method, magnetic)
            times.append(res.wall_time_s)
            errs.append(float(np.max(np.linalg.norm(pos - ref, axis=1))) if pos is not None else np.inf)
            self_pos.append(pos)
        entry = {
            "error": errs,
            "wall_time_s": times,
            "order": observed_order(dts, errs),
            "expected": expected if name == "smooth" else None,
            "reference": "phi=1/2 at dt_min/16" + ("" if magnetic else " (B = 0)"),
        }
        if name == "collisions":
            own, _ = _positions(base, fn, dts[-1] / 16, method)
            self_err = [
                float(np.max(np.linalg.norm(p - own, axis=1)))
                if p is not None and own is not None
                else np.inf
                for p in self_pos
            ]
            entry["self_error"] = self_err
            entry["self_order"] = observed_order(dts, self_err)
        positive = [e for e in errs if 0 < e < np.inf]
        smallest[magnetic] = min([smallest[magnetic], *positive])
        out["methods"][label] = entry
    for key, ref in out["references"].items():
        least = smallest[key == "with_B"]
        ref["confirmed"] = bool(ref["halving_difference"] <= 0.01 * least)
        ref["smallest_error"] = least
    return out


def run(quick: bool = True) -> dict:
    return plain(
        {
            "smooth": scene_study("smooth", quick),
            "collisions": scene_study("collisions", quick),
            "error": "max_i |r_i(T) - r_i^ref(T)| (m)",
        }
    )
