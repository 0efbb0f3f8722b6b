"""docs/model.md §8.2: two spring-bound particles on the wall slide apart at +-v0.

Each one's excursion u = (d - L0)/2 obeys m u'' = -2 k u - mu_d q E while they
separate; with W = sqrt(2k/m) and c = mu_d q E/(2k):
u(t) = -c + c cos(W t) + (v0/W) sin(W t), first stop at tan(W T) = v0/(c W),
u_max = -c + sqrt(c^2 + m v0^2/(2k)). After the stop they slide back only if the spring
force on each, 2 k u_max, exceeds the static limit mu_s q E.
Units: m, s; k = 500 N/m, E = 1000 N/C, q = 1 C, m = 1.0472 kg, v0 = 5 m/s.

Three friction settings: the preset (mu_d = 0.1, mu_s = 0.2: 2k u_max = 90 N against a
200 N limit, they stay), and mu_d = 0.05 with mu_s = 0.10 (2k u_max = 119 N > 100 N: they
come back) or mu_s = 0.14 (119 N < 140 N: they stay), i.e. within 20 % either side of
the criterion.

Tolerances: u_max 0.5 % and u(t) (max |u - u_exact| / u_max up to the stop) 0.5 %, the
accuracy docs/model.md §3 asks of the sliding contact; the stop time 1 %: the stop is a smooth
zero crossing of the separation speed (the spring pulls it through zero), located by
linear interpolation between steps, and dT/dv is steep near the stop (u'' != 0).
REBOUND integrates the same ODE (spring plus kinetic friction while they slide).
"""

from __future__ import annotations

import numpy as np

from .. import exact
from .. import rebound_check as rb
from ..common import MASS, CaseResult, row, run_scene, stop_time

K = 500.0
E = 1000.0
V0 = 5.0
SETTINGS = ((0.1, 0.2), (0.05, 0.10), (0.05, 0.14))
WHY_U = (
    "docs/model.md §3: the resting/sliding contact must reproduce 8.1/8.2 within 0.5 % at the default steps"
)
WHY_T = "the stop is a zero crossing interpolated between steps of a curved u(t): 1 % (docs/model.md §8.2)"


def measure(result) -> dict:
    a, b = result.traces[0], result.traces[1]
    t = a[:, 0]
    sep = np.linalg.norm(b[:, 1:4] - a[:, 1:4], axis=1)
    rest = float(sep[0])
    u = 0.5 * (sep - rest)
    rel = 0.5 * (b[:, 4:7] - a[:, 4:7])
    v0 = float(np.linalg.norm(rel[0]))
    v_along = rel @ (rel[0] / v0)
    stop = stop_time(t, v_along, v0)
    k_max = int(np.argmax(u))
    came_back = bool(u[-1] < u[k_max] - 1e-3 * abs(u[k_max]))
    return {"t": t, "u": u, "u_max": float(u[k_max]), "stop": stop, "came_back": came_back, "rest": rest}


def run_one(mu_d: float, mu_s: float, overrides=None, with_rebound: bool = True) -> dict:
    ref = exact.spring_pair(V0, MASS, K, E, mu_d, mu_s)
    settings = {
        "contact.friction_dynamic": mu_d,
        "contact.friction_static": mu_s,
        "spring.stiffness": K,
        "field.E": [E, 0.0, 0.0],
        "particles.velocities": [[0, -V0, 0], [0, V0, 0]],
        "duration": 0.15,
    }
    res = run_scene("spring-pair", settings, overrides)
    m = measure(res)
    before = m["t"] <= min(ref["stop_time"], m["stop"] if m["stop"] is not None else np.inf)
    u_ex = exact.spring_pair_u(m["t"][before], V0, MASS, K, E, mu_d)
    u_err = float(np.max(np.abs(m["u"][before] - u_ex)) / ref["u_max"])
    out = {
        "mu_d": mu_d,
        "mu_s": mu_s,
        "exact": ref,
        "measured": m,
        "u_t_error": u_err,
        "status": res.status,
        "warnings": res.warnings,
        "steps": res.steps["accepted"],
        "spring_force": 2 * K * ref["u_max"],
        "static_limit": mu_s * E,
    }
    if with_rebound:
        P = [[5.95, -0.25, 0.0], [5.95, 0.25, 0.0]]
        V = [[0.0, -V0, 0.0], [0.0, V0, 0.0]]
        r = rb.spring_pair(P, V, MASS, K, m["rest"], E, mu_d, m["t"][before])
        r["u_t_error"] = float(np.nanmax(np.abs(r["u"] - u_ex)) / ref["u_max"])
        r["comes_back"] = bool(2 * K * r["u_max"] > mu_s * E)
        out["rebound"] = r
    return out


def run(quick: bool = True, overrides: dict | None = None) -> CaseResult:
    cr = CaseResult("spring_pair", "Two spring-bound particles sliding apart", "8.2")
    for mu_d, mu_s in SETTINGS:
        d = run_one(mu_d, mu_s, overrides)
        ref, m, r = d["exact"], d["measured"], d.get("rebound")
        label = f"spring pair mu_d={mu_d:g} mu_s={mu_s:g}"
        extra = {"warnings": d["warnings"], "steps": d["steps"]}
        cr.rows += [
            row(
                f"{label}: u_max",
                ref["u_max"],
                m["u_max"],
                5e-3,
                units="m",
                justification=WHY_U,
                section="8.2",
                rebound=r["u_max"] if r else None,
                extra=extra,
            ),
            row(
                f"{label}: first stop time",
                ref["stop_time"],
                m["stop"],
                1e-2,
                units="s",
                justification=WHY_T,
                section="8.2",
                rebound=r["stop_time"] if r else None,
            ),
            row(
                f"{label}: max |u(t) - u_exact| / u_max before the stop",
                0.0,
                d["u_t_error"],
                5e-3,
                kind="bound",
                justification=WHY_U,
                section="8.2",
                rebound=r["u_t_error"] if r else None,
            ),
            row(
                f"{label}: comes back (2k u_max = {d['spring_force']:.1f} N vs mu_s qE = "
                f"{d['static_limit']:.0f} N)",
                ref["comes_back"],
                m["came_back"],
                0.0,
                kind="match",
                justification="a yes/no outcome of the static-friction criterion: must match",
                section="8.2",
                rebound=r["comes_back"] if r else None,
            ),
        ]
        cr.data[label] = {
            "spring_force": d["spring_force"],
            "static_limit": d["static_limit"],
            "warnings": d["warnings"],
            "steps": d["steps"],
            "mu_d": mu_d,
            "mu_s": mu_s,
            "trace": {
                "t": m["t"],
                "u": m["u"],
                "stop_time": ref["stop_time"],
                "u_max": ref["u_max"],
                "comes_back": ref["comes_back"],
                "came_back": m["came_back"],
            },
        }
    return cr
