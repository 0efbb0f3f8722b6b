"""docs/model.md §3, failure 2: a particle hits the wall at c = 50 m/s.

Since 50 m/s > v_star (1 - e_min/e0) = 6 m/s, e = e_min = 0.2: it must leave at
e c = 10 m/s (within 1 %) and penetrate at most 5 % of a radius with the default
settings; at every fixed Dt up to Dt_max = 2.5e-3 s and every arrival phase (the
fraction of a step at which it reaches the wall) it must not tunnel, not turn back
farther from the wall than c Dt + skin (no bounce at a distance), rebound at e c within
1 % and the fixed-point iteration must converge. Tolerances are docs/model.md's own.
Units: m/s; penetration and turning distance in radii (a = 0.05 m).

The chart plots the worst penetration and turning distance over the phases against Dt,
for the default rule and, beside it, the paper's literal rule (``contact.rule = paper``,
``integrator.impulse_entry = paper``), which is not checked (it is known to fail).
"""

from __future__ import annotations

import numpy as np

from ..common import RADIUS, SKIN, CaseResult, row, run_scene

C = 50.0
E_MIN = 0.2
DTS_QUICK = (2.5e-4, 1e-3, 2.5e-3)
DTS_FULL = (1e-4, 2.5e-4, 5e-4, 1e-3, 1.5e-3, 2.5e-3)
PHASES = (0.0, 0.17, 0.5, 0.83)
WHY = "docs/model.md §3 failure 2"


def measure(result) -> dict:
    """Penetration and turning gap (radii), rebound speed (m/s), tunnelling, from the trace."""
    a = RADIUS
    tr = result.traces[0]
    gap = 6.0 - tr[:, 1] - a
    speed = tr[:, 4]  # towards the wall (+x)
    turned = np.nonzero(speed < 0.0)[0]
    out = {
        "penetration": float(max(-gap.min(), 0.0) / a),
        "tunnelled": bool(np.any(tr[:, 1] > 6.0 + a)),
        "rebound": float(-speed[-1]),
        "status": result.status,
    }
    if turned.size:
        k = int(turned[0])
        out["turning_gap"] = float(gap[max(k - 1, 0)] / a)
    else:
        out["turning_gap"] = float("nan")
    return out


def sweep(dts, settings_extra=None, overrides=None) -> list[dict]:
    rows = []
    for dt in dts:
        worst = {
            "penetration": 0.0,
            "turning_gap": -np.inf,
            "rebound_error": 0.0,
            "tunnelled": False,
            "failed": 0,
        }
        for phase in PHASES:
            x0 = 5.95 - C * dt * (10.0 + phase)
            settings = {
                "integrator.method": "fixed-phi",
                "integrator.dt0": dt,
                "particles.positions": [[x0, 0, 0]],
                "particles.velocities": [[C, 0, 0]],
                "duration": 30 * dt,
                **(settings_extra or {}),
            }
            res = run_scene("wall-impact", settings, overrides)
            m = measure(res)
            if res.status != "done":
                worst["failed"] += 1
                continue
            worst["penetration"] = max(worst["penetration"], m["penetration"])
            tg = m["turning_gap"] if np.isfinite(m["turning_gap"]) else np.inf
            worst["turning_gap"] = max(worst["turning_gap"], tg)
            worst["rebound_error"] = max(worst["rebound_error"], abs(m["rebound"] / (E_MIN * C) - 1.0))
            worst["tunnelled"] |= m["tunnelled"]
        worst["dt"] = dt
        worst["bound"] = (C * dt + SKIN * RADIUS) / RADIUS
        rows.append(worst)
    return rows


def run(quick: bool = True, overrides: dict | None = None) -> CaseResult:
    cr = CaseResult("wall_impact", "A 50 m/s wall impact", "3 (failure 2)")
    res = run_scene("wall-impact", {"particles.velocities": [[C, 0, 0]]}, overrides)
    m = measure(res)
    cr.rows += [
        row(
            "wall impact default: rebound speed / (e c)",
            E_MIN * C,
            m["rebound"],
            0.01,
            units="m/s",
            justification=WHY + ": leaves at e times its impact speed within 1 %",
            section="3",
        ),
        row(
            "wall impact default: penetration",
            0.0,
            m["penetration"],
            0.05,
            kind="bound",
            units="radii",
            justification=WHY + ": at most 5 % of a radius with the default settings",
            section="3",
        ),
    ]
    dts = DTS_QUICK if quick else DTS_FULL
    split = sweep(dts, None, overrides)
    paper = sweep(dts, {"contact.rule": "paper", "integrator.impulse_entry": "paper"}, None)
    for w in split:
        label = f"wall impact fixed dt={w['dt']:.3g} s (worst of {len(PHASES)} arrival phases)"
        cr.rows += [
            row(
                f"{label}: runs failed or tunnelled",
                0,
                w["failed"] + int(w["tunnelled"]),
                0,
                kind="bound",
                justification=WHY + ": no tunnelling, no diverging fixed point at any Dt <= Dt_max",
                section="3",
                units="count",
            ),
            row(
                f"{label}: penetration",
                0.0,
                w["penetration"],
                0.05,
                kind="bound",
                units="radii",
                justification=WHY + ": 5 % of a radius",
                section="3",
            ),
            row(
                f"{label}: turning distance <= c dt + skin",
                0.0,
                w["turning_gap"],
                w["bound"],
                kind="bound",
                units="radii",
                justification=WHY + ": no bounce at a distance (turns within c Dt + skin)",
                section="3",
            ),
            row(
                f"{label}: rebound speed error",
                0.0,
                w["rebound_error"],
                0.01,
                kind="bound",
                justification=WHY + ": e c within 1 %",
                section="3",
            ),
        ]
    cr.data = {"split": split, "paper": paper}
    cr.charts.append(
        {
            "file": "wall_impact.png",
            "kind": "wall_impact",
            "title": "50 m/s wall impact: penetration and turning distance against the step",
            "reading": "",
        }
    )
    return cr
