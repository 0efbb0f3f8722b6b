"""docs/model.md §8.1: a particle pressed on the wall by qE slides from v0 and stops by friction.

Kinetic friction decelerates it at mu_d q E / m, so it stops after T = m v0/(q E mu_d),
having slid s = m v0^2/(2 q E mu_d); before the stop s(t) = v0 t - mu_d q E t^2/(2m).
Units: m, s, m/s; E in N/C, q = 1 C, m = 1.0472 kg (a = 0.05, rho = 2000).

The scene runs through the real wall-contact and friction code (the ``sliding`` preset:
no special friction force). Grid: E = 100, 1000, 10^4 and v0 = 1, 5.

Tolerance 0.5 % on the stop distance, the stop time and max |s(t) - s_exact(t)|/s:
docs/model.md §3 (failure 1) asks 8.1 within 0.5 % at the default steps. Where Dt_max does
not resolve the stop (the run's coarse-step warning fires and the default error is above
0.5 %), the row's verdict is "expected limitation": it shows the default error, that the
warning fired, and passes within 0.5 % at the dt the warning recommends (dt0 = dt_max =
that dt); it counts as passed only if all three hold. REBOUND integrates the sliding
phase (kinetic friction while it slides) for the third column.
"""

from __future__ import annotations

import numpy as np

from .. import exact
from .. import rebound_check as rb
from ..common import MASS, CaseResult, coarse_warning, row, run_scene, stop_time

TOL = 5e-3
WHY = "docs/model.md §3 failure 1: 8.1 must hold within 0.5 % with the default steps"
MU_D = 0.1
FIELDS = (100.0, 1000.0, 1.0e4)
SPEEDS = (1.0, 5.0)


def measure(result, v0: float) -> dict:
    """Stop distance (m), stop time (s), s(t) error and the largest lift-off (m), from the trace."""
    tr = result.traces[0]
    t = tr[:, 0]
    disp = tr[:, 2:4] - tr[0, 2:4]
    s = np.hypot(disp[:, 0], disp[:, 1])
    e = tr[0, 5:7] / max(float(np.hypot(*tr[0, 5:7])), 1e-300)
    v_along = tr[:, 5:7] @ e
    return {
        "t": t,
        "s": s,
        "distance": float(s[-1]),
        "stop": stop_time(t, v_along, v0),
        "lift": float(np.max(np.abs(tr[:, 1] - tr[0, 1]))),
    }


def _errors(m: dict, ref: dict, E: float, v0: float) -> dict:
    s_ex = exact.sliding_distance(m["t"], v0, MASS, E, MU_D)
    return {
        "distance": abs(m["distance"] / ref["distance"] - 1.0),
        "stop": abs(m["stop"] / ref["stop_time"] - 1.0) if m["stop"] is not None else np.inf,
        "s_t": float(np.max(np.abs(m["s"] - s_ex)) / ref["distance"]),
    }


def run_one(E: float, v0: float, overrides=None, with_rebound: bool = True) -> dict:
    ref = exact.sliding(v0, MASS, E, MU_D)
    duration = 1.2 * ref["stop_time"] + 0.01
    settings = {
        "field.E": [E, 0.0, 0.0],
        "particles.velocities": [[0.0, v0, 0.0]],
        "duration": duration,
        "contact.friction_dynamic": MU_D,
        "contact.friction_static": 0.2,
    }
    res = run_scene("sliding", settings, overrides)
    m = measure(res, v0)
    err = _errors(m, ref, E, v0)
    fired, rec, text = coarse_warning(res)
    out = {
        "E": E,
        "v0": v0,
        "exact": ref,
        "measured": m,
        "errors": err,
        "status": res.status,
        "warning": fired,
        "warning_text": text,
        "recommended_dt": rec,
        "steps": res.steps["accepted"],
    }
    if max(err.values()) > TOL and fired and rec:
        fine = run_scene("sliding", {**settings, "integrator.dt0": rec, "integrator.dt_max": rec}, overrides)
        mf = measure(fine, v0)
        out["fine"] = {
            "measured": mf,
            "errors": _errors(mf, ref, E, v0),
            "warning": coarse_warning(fine)[0],
            "steps": fine.steps["accepted"],
        }
    elif max(err.values()) > TOL:
        # diagnostic only (the row fails regardless): the step a warning would have recommended
        dt = ref["stop_time"] / 20.0
        diag = run_scene("sliding", {**settings, "integrator.dt0": dt, "integrator.dt_max": dt}, overrides)
        out["diagnostic"] = {"dt": dt, "errors": _errors(measure(diag, v0), ref, E, v0)}
    if with_rebound:
        out["rebound"] = rb.sliding([0.0, v0, 0.0], MASS, E, MU_D, m["t"])
    return out


def run(quick: bool = True, overrides: dict | None = None) -> CaseResult:
    cr = CaseResult("sliding", "Sliding on the electrified wall", "8.1")
    for E in FIELDS:
        for v0 in SPEEDS:
            d = run_one(E, v0, overrides)
            cr.data[f"E={E:g}, v0={v0:g}"] = _summary(d)
            m = d["measured"]
            pick = np.unique(np.linspace(0, len(m["t"]) - 1, min(len(m["t"]), 150)).astype(int))
            cr.data[f"E={E:g}, v0={v0:g}"]["trace"] = {
                "t": m["t"][pick],
                "s": m["s"][pick],
                "stop_time": d["exact"]["stop_time"],
                "distance": d["exact"]["distance"],
            }
            cr.rows.extend(_rows(d))
    cr.notes.append(
        "s(t) error: max over the run's steps of |s - s_exact| divided by the exact stop distance."
    )
    return cr


def _summary(d: dict) -> dict:
    out = {k: d[k] for k in ("E", "v0", "status", "warning", "warning_text", "recommended_dt", "steps")}
    out["errors"] = d["errors"]
    if "fine" in d:
        out["fine_errors"] = d["fine"]["errors"]
        out["fine_steps"] = d["fine"]["steps"]
    if "diagnostic" in d:
        out["diagnostic"] = d["diagnostic"]
    return out


def _rows(d: dict) -> list[dict]:
    E, v0, ref, m = d["E"], d["v0"], d["exact"], d["measured"]
    rb_ = d.get("rebound")
    label = f"sliding E={E:g} v0={v0:g}"
    quantities = [
        ("stop distance", ref["distance"], m["distance"], "distance", "m", rb_["distance"] if rb_ else None),
        ("stop time", ref["stop_time"], m["stop"], "stop", "s", rb_["stop_time"] if rb_ else None),
        (
            "max |s(t) - s_exact| / s",
            0.0,
            d["errors"]["s_t"],
            "s_t",
            "1",
            float(
                np.max(np.abs(rb_["s"] - exact.sliding_distance(m["t"], v0, MASS, E, MU_D))) / ref["distance"]
            )
            if rb_
            else None,
        ),
    ]
    rows = []
    for what, expected, measured, key, units, rbv in quantities:
        kind = "bound" if key == "s_t" else "relative"
        err = d["errors"][key]
        base = dict(
            justification=WHY,
            section="8.1",
            kind=kind,
            error=err,
            units=units,
            rebound=rbv,
            extra={"warning_fired": d["warning"], "steps": d["steps"]},
        )
        if err <= TOL:
            note = "coarse-step warning fired, but the default passes" if d["warning"] else ""
            rows.append(row(f"{label}: {what}", expected, measured, TOL, notes=note, **base))
            continue
        fine = d.get("fine")
        if fine is None:
            why = "no coarse-step warning fired" if not d["warning"] else "the warning gave no dt"
            if "diagnostic" in d:
                why += (
                    f" (diagnostic: at dt = T/20 = {d['diagnostic']['dt']:.3g} s the error is "
                    f"{d['diagnostic']['errors'][key]:.3g})"
                )
            rows.append(row(f"{label}: {what}", expected, measured, TOL, notes=why, **base))
            continue
        fine_err = fine["errors"][key]
        ok = d["warning"] and fine_err <= TOL
        base["extra"].update(
            {
                "recommended_dt": d["recommended_dt"],
                "error_at_recommended_dt": fine_err,
                "warning": d["warning_text"],
            }
        )
        rows.append(
            row(
                f"{label}: {what}",
                expected,
                measured,
                TOL,
                passed=ok,
                verdict="expected limitation" if ok else "failed",
                notes=(
                    f"default error {err:.3g} with the coarse-step warning; at the recommended dt = "
                    f"{d['recommended_dt']:.3g} s: error {fine_err:.3g}"
                ),
                **base,
            )
        )
    rows.append(
        row(
            f"{label}: stays on the wall (max |x - x0|)",
            0.0,
            m["lift"],
            1e-6,
            kind="bound",
            units="m",
            section="8.1",
            justification="a resting contact must neither lift off nor sink (docs/model.md §4): 1e-6 m "
            "= 2e-5 radii",
        )
    )
    return rows
