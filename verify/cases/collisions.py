"""docs/model.md §8.4 and 3: head-on and oblique collisions without smooth forces.

Head-on: u_j' - u_i' = -e (u_j - u_i) with e = max(e0 (1 - dv_n/v_star), e_min) (e0 = 0.5,
e_min = 0.2, v_star = 10 m/s) or a constant e; momentum unchanged; kinetic energy lost
(1 - e^2) mu (u_i - u_j)^2/2 with mu = m_i m_j/(m_i + m_j). Units: m/s, kg, J.

Oblique (stick versus slip, docs/model.md §3 friction): closing speed c along the normal and
tangential relative velocity w. The normal impulse is P = mu (1 + e) c; the impulse that
stops the slip is J_stick = mu w; by hand, the pair sticks iff J_stick <= mu_s P, i.e.
w <= mu_s (1 + e) c (0.56 m/s at c = 2 m/s, e = 0.4, mu_s = 0.2), and then leaves with
equal tangential velocities; otherwise it slips with the impulse mu_d P (mu_d = 0.1)
against w. Checked at w = 0.5x and 2x that threshold, for a sphere pair and for the
wall (mu = m_i), and at 0.9x and 1.1x. The spheres start touching (gap 1e-6 radii, inside the contact skin)
so the normal is exactly x when the impact is resolved.

Tolerances: no smooth force acts, so the post-impact velocities are one algebraic
impulse from the start state: velocities and e to 1e-12 (relative to the closing
speed), energy to 1e-12 of the initial kinetic energy, momentum to 1e-14 (docs/model.md §3:
"momentum must be conserved to round-off"). REBOUND's own hard-sphere collision with the
same restitution law is the third column of the head-on rows.
"""

from __future__ import annotations

import math

import numpy as np

from .. import exact
from .. import rebound_check as rb
from ..common import RADIUS, CaseResult, mass_of, row, run_scene

E0, EMIN, VSTAR = 0.5, 0.2, 10.0
MU_S, MU_D = 0.2, 0.1
WHY_ALG = "no smooth force: one algebraic impulse, exact up to round-off (1e-12)"
WHY_P = "docs/model.md §3: momentum conserved to round-off by every particle-particle contact"


def law(dv: float) -> float:
    return exact.restitution(dv, E0, EMIN, VSTAR)


def head_on_run(a_i: float, a_j: float, dv: float, constant: float | None, overrides=None) -> dict:
    x_i, x_j = -0.2, 0.2
    u_i, u_j = 0.5 * dv, -0.5 * dv
    gap = (x_j - x_i) - (a_i + a_j)
    settings = {
        "particles.positions": [[x_i, 0, 0], [x_j, 0, 0]],
        "particles.radii": [a_i, a_j],
        "particles.velocities": [[u_i, 0, 0], [u_j, 0, 0]],
        "duration": 2.0 * gap / dv + 0.01,
        "contact.restitution": E0,
        "contact.restitution_min": EMIN,
        "contact.v_star": VSTAR,
        "contact.law": "velocity",
    }
    if constant is not None:
        settings.update({"contact.law": "constant", "contact.restitution": constant})
    res = run_scene("head-on", settings, overrides)
    m_i, m_j = mass_of(a_i), mass_of(a_j)
    e = constant if constant is not None else law(dv)
    ref = exact.head_on(m_i, m_j, u_i, u_j, e)
    a, b = res.traces[0], res.traces[1]
    ui2, uj2 = float(a[-1, 4]), float(b[-1, 4])
    p0 = m_i * a[0, 4:7] + m_j * b[0, 4:7]
    p1 = m_i * a[-1, 4:7] + m_j * b[-1, 4:7]
    ke0 = 0.5 * (m_i * a[0, 4:7] @ a[0, 4:7] + m_j * b[0, 4:7] @ b[0, 4:7])
    ke1 = 0.5 * (m_i * a[-1, 4:7] @ a[-1, 4:7] + m_j * b[-1, 4:7] @ b[-1, 4:7])
    r = rb.head_on(
        m_i, m_j, a_i, a_j, x_i, x_j, u_i, u_j, (lambda v: constant) if constant is not None else law
    )
    return {
        "dv": dv,
        "e": e,
        "ref": ref,
        "u_i": ui2,
        "u_j": uj2,
        "e_measured": -(uj2 - ui2) / (u_j - u_i),
        "momentum_error": float(np.linalg.norm(p1 - p0) / (m_i * abs(u_i) + m_j * abs(u_j))),
        "loss": ke0 - ke1,
        "ke0": ke0,
        "rebound": r,
        "rebound_e": -(r["u_j"] - r["u_i"]) / (u_j - u_i),
        "ledger_dissipated": res.ledger["dissipated"],
    }


def oblique_run(partner: str, w: float, c: float = 2.0, overrides=None) -> dict:
    """One impact started in contact: i at (c, w, 0) against a resting sphere j or the wall."""
    a = RADIUS
    m = mass_of(a)
    e = law(c)
    if partner == "sphere":
        settings = {
            "particles.positions": [[0.0, 0.0, 0.0], [2 * a * (1 + 1e-6), 0.0, 0.0]],
            "particles.velocities": [[c, w, 0.0], [0.0, 0.0, 0.0]],
            "duration": 0.01,
            "contact.friction_static": MU_S,
            "contact.friction_dynamic": MU_D,
            "analysis": "none",
        }
        res = run_scene("head-on", settings, overrides)
        ref = exact.oblique_impact(m, m, c, w, e, MU_S, MU_D)
        vi, vj = res.traces[0][-1, 4:7], res.traces[1][-1, 4:7]
        w_i, w_j = float(vi[1]), float(vj[1])
        w_rel = w_i - w_j
        u_rel = float(vj[0] - vi[0])
        p_err = float(np.linalg.norm(vi + vj - np.array([c, w, 0.0])) / math.hypot(c, w))
    else:
        x0 = 6.0 - a * (1 + 1e-6)
        settings = {
            "particles.positions": [[x0, 0.0, 0.0]],
            "particles.velocities": [[c, w, 0.0]],
            "duration": 0.01,
            "contact.friction_static": MU_S,
            "contact.friction_dynamic": MU_D,
            "analysis": "none",
        }
        res = run_scene("wall-impact", settings, overrides)
        ref = exact.oblique_impact(m, math.inf, c, w, e, MU_S, MU_D)
        vi = res.traces[0][-1, 4:7]
        w_i, w_j = float(vi[1]), 0.0
        w_rel = w_i
        u_rel = -float(vi[0])
        p_err = None
    regime = "stick" if abs(w_rel) <= 1e-9 * abs(w) else "slip"
    return {
        "partner": partner,
        "w": w,
        "c": c,
        "e": e,
        "ref": ref,
        "w_i": w_i,
        "w_j": w_j,
        "regime": regime,
        "rebound_normal": u_rel,
        "momentum_error": p_err,
    }


def run(quick: bool = True, overrides: dict | None = None) -> CaseResult:
    cr = CaseResult("collisions", "Head-on and oblique collisions", "8.4, 3")
    a = RADIUS
    # the restitution law against the closing speed (equal spheres)
    law_points = []
    for dv in (1.0, 2.0, 4.0, 6.0, 8.0, 12.0, 20.0):
        d = head_on_run(a, a, dv, None, overrides)
        law_points.append(
            {"dv": dv, "e_law": d["e"], "e_solver": d["e_measured"], "e_rebound": d["rebound_e"]}
        )
        cr.rows.append(
            row(
                f"head-on dv={dv:g} m/s: restitution e",
                d["e"],
                d["e_measured"],
                1e-12,
                kind="absolute",
                justification=WHY_ALG,
                section="3, 8.4",
                rebound=d["rebound_e"],
            )
        )
        if dv in (2.0, 20.0):
            cr.rows += _conservation_rows(f"head-on dv={dv:g} m/s", d)
    # unequal masses, velocity law and the constant form
    a_j = 0.08
    for constant in (None, 0.2, 0.5, 0.9):
        d = head_on_run(a, a_j, 3.0, constant, overrides)
        tag = "law e(3 m/s)=0.35" if constant is None else f"constant e={constant:g}"
        label = f"head-on m_j/m_i={(a_j / a) ** 3:.2f} {tag}"
        cr.rows.append(
            row(
                f"{label}: u_i'",
                d["ref"]["u_i"],
                d["u_i"],
                1e-12 * 3.0,
                kind="absolute",
                units="m/s",
                justification=WHY_ALG,
                section="8.4",
                rebound=d["rebound"]["u_i"],
            )
        )
        cr.rows.append(
            row(
                f"{label}: u_j'",
                d["ref"]["u_j"],
                d["u_j"],
                1e-12 * 3.0,
                kind="absolute",
                units="m/s",
                justification=WHY_ALG,
                section="8.4",
                rebound=d["rebound"]["u_j"],
            )
        )
        cr.rows += _conservation_rows(label, d)
    cr.data["restitution_law"] = law_points
    # oblique: stick versus slip, both sides of the hand prediction
    c = 2.0
    threshold = MU_S * (1 + law(c)) * c
    cr.data["stick_threshold_w"] = threshold
    for partner in ("sphere", "wall"):
        for factor in (0.5, 0.9, 1.1, 2.0):
            w = factor * threshold
            d = oblique_run(partner, w, c, overrides)
            ref = d["ref"]
            label = f"oblique {partner} c=2 w={w:.3g} ({factor:g}x threshold {threshold:.3g} m/s)"
            cr.rows.append(
                row(
                    f"{label}: regime (J_stick/(mu_s P) = {ref['ratio']:.2f})",
                    ref["regime"],
                    d["regime"],
                    0.0,
                    kind="match",
                    section="3",
                    justification="stick iff J_stick <= mu_s P, predicted by hand: must match",
                )
            )
            cr.rows.append(
                row(
                    f"{label}: tangential velocity of i after",
                    w + ref["dw_i"],
                    d["w_i"],
                    1e-12 * w,
                    kind="absolute",
                    units="m/s",
                    justification=WHY_ALG,
                    section="3",
                )
            )
            cr.rows.append(
                row(
                    f"{label}: normal rebound speed",
                    law(c) * c,
                    d["rebound_normal"],
                    1e-12 * c,
                    kind="absolute",
                    units="m/s",
                    justification=WHY_ALG,
                    section="3",
                )
            )
            if d["momentum_error"] is not None:
                cr.rows.append(
                    row(
                        f"{label}: momentum",
                        0.0,
                        d["momentum_error"],
                        1e-14,
                        kind="bound",
                        justification=WHY_P,
                        section="3",
                    )
                )
    return cr


def _conservation_rows(label: str, d: dict) -> list[dict]:
    return [
        row(
            f"{label}: momentum (relative change)",
            0.0,
            d["momentum_error"],
            1e-14,
            kind="bound",
            justification=WHY_P,
            section="3, 8.4",
        ),
        row(
            f"{label}: energy lost / initial kinetic energy",
            d["ref"]["energy_loss"] / d["ke0"],
            d["loss"] / d["ke0"],
            1e-12,
            kind="absolute",
            justification=WHY_ALG,
            section="8.4",
        ),
        row(
            f"{label}: ledger books the loss as contact work (/KE0)",
            d["ref"]["energy_loss"] / d["ke0"],
            d["ledger_dissipated"] / d["ke0"],
            1e-12,
            kind="absolute",
            section="9",
            justification="docs/model.md §9: contact work = kinetic-energy change of the impulses: round-off",
        ),
    ]
