"""docs/model.md §9: the energy ledger on a contact-free cluster.

27 spheres on a 3 x 3 x 3 lattice 0.6 m apart (no contacts: the closest pair stays far
from touching), the near-field law (alpha1 = 0.5, beta1 = 1, alpha2 = 0.25, beta2 = 2),
uniform E = (10, 0, 0) N/C and B = (0, 0, 2) T, fixed steps iterated to round-off
(tol 1e-14). The total energy

    H = sum_i m_i |v_i|^2 / 2 + sum_{i<j} (alpha1 ln d_ij + alpha2 / d_ij) - sum_i q_i E . r_i

(J; the pair potential is the antiderivative of the law, the Lorentz force does no work)
is computed here from the traced positions and velocities, independently of the
solver's ledger, and its largest drift over the run must fall with Dt at the
integrator's order: 2 for phi = 1/2 and Boris, 1 for phi = 0 (forward Euler) and
phi = 1 (backward Euler). Tolerance on the observed order: 0.15 (the pairwise slopes of a
clean asymptotic regime agree to a few hundredths; 0.15 is the issue's bound).
The solver's own ledger must agree with this energy (1e-9 of the energy scale: it
evaluates the same sums in another order) and book no dissipation; a pure gyration
must show no drift beyond round-off with the trapezoid or Boris (1e-11 over 100 steps:
the Lorentz force does no work, and both keep |v| exactly).
"""

from __future__ import annotations

import numpy as np

from ..common import MASS, CaseResult, observed_order, row, run_scene

LAW = {"alpha1": 0.5, "beta1": 1.0, "alpha2": 0.25, "beta2": 2.0}
E_FIELD = [10.0, 0.0, 0.0]
B_FIELD = [0.0, 0.0, 2.0]
METHODS = {
    "phi=1/2": ({"integrator.method": "fixed-phi", "integrator.phi": 0.5}, 2.0),
    "phi=1": ({"integrator.method": "fixed-phi", "integrator.phi": 1.0}, 1.0),
    "phi=0 (euler)": ({"integrator.method": "euler"}, 1.0),
    "boris": ({"integrator.method": "boris"}, 2.0),
}
DTS_QUICK = (0.004, 0.002, 0.001)
DTS_FULL = (0.008, 0.004, 0.002, 0.001, 0.0005)
ORDER_TOL = 0.15


def lattice(n: int = 3, spacing: float = 0.6) -> np.ndarray:
    return np.array([[i, j, k] for i in range(n) for j in range(n) for k in range(n)], float) * spacing


def cluster_settings(dt: float, duration: float = 0.2, extra: dict | None = None) -> dict:
    grid = lattice()
    return {
        "particles.positions": grid.tolist(),
        "particles.velocities": np.zeros_like(grid).tolist(),
        "particles.radii": [],
        "near_field.alpha1": LAW["alpha1"],
        "near_field.beta1": LAW["beta1"],
        "near_field.alpha2": LAW["alpha2"],
        "near_field.beta2": LAW["beta2"],
        "field.E": E_FIELD,
        "field.B": B_FIELD,
        "integrator.dt0": dt,
        "integrator.dt_max": dt,
        "integrator.tol": 1e-14,
        "integrator.max_iterations": 200,
        "duration": duration,
        "analysis": "none",
        "output.trace": list(range(len(grid))),
        "output.ledger_every": 1,
        "contact": None,
        **(extra or {}),
    }


def energy(traces: dict, q: float = 1.0, m: float = MASS) -> np.ndarray:
    """H(t) (J) from the traces of every particle (rows t, x, y, z, vx, vy, vz)."""
    ids = sorted(traces)
    X = np.stack([traces[i][:, 1:4] for i in ids], axis=1)  # (T, N, 3)
    V = np.stack([traces[i][:, 4:7] for i in ids], axis=1)
    kinetic = 0.5 * m * (V * V).sum(axis=(1, 2))
    diff = X[:, :, None, :] - X[:, None, :, :]
    d = np.sqrt((diff * diff).sum(axis=3))
    iu = np.triu_indices(len(ids), 1)
    dd = d[:, iu[0], iu[1]]
    pair = (LAW["alpha1"] * np.log(dd) + LAW["alpha2"] / dd).sum(axis=1)
    field = -q * (X @ np.asarray(E_FIELD)).sum(axis=1)
    return kinetic + pair + field, float(np.min(dd))


def run(quick: bool = True, overrides: dict | None = None) -> CaseResult:
    cr = CaseResult("ledger", "Energy ledger on a contact-free cluster", "9")
    dts = DTS_QUICK if quick else DTS_FULL
    study = {}
    for label, (method, expected) in METHODS.items():
        drifts, solver_drifts, agree, dmin = [], [], 0.0, np.inf
        for dt in dts:
            res = run_scene("head-on", cluster_settings(dt, extra=method), overrides)
            H, dm = energy(res.traces)
            dmin = min(dmin, dm)
            scale = float(np.max(np.abs(H)))
            drifts.append(float(np.max(np.abs(H - H[0]))))
            solver_drifts.append(res.ledger["drift_max"])
            rows = np.asarray(res.ledger["rows"])
            dH_solver = rows[-1, 6] - rows[0, 6]
            agree = max(agree, abs((H[-1] - H[0]) - dH_solver) / max(scale, 1e-300))
            if label == "phi=1/2" and dt == dts[-1]:
                dissipated = res.ledger["dissipated"]
        order = observed_order(dts, drifts)
        study[label] = {
            "dts": list(dts),
            "drift": drifts,
            "solver_drift": solver_drifts,
            "order": order,
            "expected": expected,
            "min_distance": dmin,
            "ledger_agreement": agree,
        }
        cr.rows.append(
            row(
                f"ledger drift order, {label} (fixed steps {dts[0]:g}..{dts[-1]:g} s)",
                expected,
                order["fit"],
                ORDER_TOL,
                kind="absolute",
                section="9",
                justification="drift falls at the integrator's order; 0.15 is the issue's bound",
                extra={"pairwise": order["pairwise"], "drifts": drifts},
            )
        )
        cr.rows.append(
            row(
                f"ledger agrees with the energy computed here, {label}",
                0.0,
                agree,
                1e-9,
                kind="bound",
                section="9",
                justification="the same sums in another order: round-off, 1e-9 of |H|",
            )
        )
    cr.rows.append(
        row(
            "ledger books no dissipation without contacts (J)",
            0.0,
            dissipated,
            1e-12,
            kind="bound",
            units="J",
            section="9",
            justification="no contact, no impulse: exactly zero",
        )
    )
    closest = min(s["min_distance"] for s in study.values())
    cr.rows.append(
        row(
            "cluster stays contact-free: 2a / closest centre distance",
            0.0,
            0.1 / closest,
            1.0,
            kind="bound",
            section="9",
            justification="below 1 no pair touches (2a = 0.1 m): a contact-free check needs none",
        )
    )
    # the Lorentz force does no work: pure gyration
    for method in ("fixed-phi", "boris"):
        res = run_scene(
            "gyration",
            {
                "field.E": [0, 0, 0],
                "integrator.method": method,
                "integrator.dt0": 0.005,
                "integrator.tol": 1e-15,
                "duration": 0.5,
                "output.ledger_every": 1,
            },
            overrides,
        )
        rel = res.ledger["drift_max"] / res.ledger["scale"]
        cr.rows.append(
            row(
                f"pure gyration ({method}, omega dt = 0.48, 100 steps): ledger drift / energy",
                0.0,
                rel,
                1e-11,
                kind="bound",
                section="9, 8.5",
                justification="q v x B does no work and both schemes keep |v|: round-off (the "
                "iteration stops at ~16 eps per step, 100 steps)",
            )
        )
    cr.data = study
    cr.charts.append(
        {"file": "ledger.png", "kind": "ledger", "title": "Energy drift against the step", "reading": ""}
    )
    return cr
