"""docs/model.md §8.5: the known numerical behaviour of the integrators, as exact checks.

Pure gyration: one charge (q = 1 C, m = 1.0472 kg) in B = (0, 0, 100) T, E = 0, v0 =
(5, 0, 0) m/s, so omega = q|B|/m = 95.49 rad/s and |v_perp| = 5 m/s exactly.

* forward Euler (phi = 0) multiplies |v_perp| by sqrt(1 + (omega dt)^2) every step;
* backward Euler (phi = 1) divides it by the same factor;
* the trapezoid (phi = 1/2) and the Boris pusher keep it (Boris at any step);
* the Jacobi fixed point of the phi-rule multiplies its error by phi |omega| dt per
  sweep, so a fixed step iterates to convergence for |omega| dt < 1/phi and fails beyond
  (the solver reports the contraction ratio it saw);
* the adaptive step control rescues a step far past that limit (omega dt_max = 5).

The fixed-point rows run 20 steps at 0.9x and 1.1x the limit with tol 1e-13 and up to
3000 sweeps (0.9^300 is below 1e-13, so 0.9x must converge).

Tolerances: these are identities of the update formulas, so round-off: 1e-12 per step
for the explicit ones, 1e-11 for the iterated ones (the iteration stops at ~16 eps), the
reported contraction ratio to its three printed digits (5e-3).
"""

from __future__ import annotations

import math
import re

import numpy as np

from .. import exact
from ..common import MASS, CaseResult, row, run_scene

OMEGA = 100.0 / MASS


def pure(method: str, x: float, steps: int, overrides=None, **extra):
    dt = x / OMEGA
    settings = {
        "field.E": [0, 0, 0],
        "field.B": [0, 0, 100.0],
        "particles.velocities": [[5.0, 0, 0]],
        "integrator.method": method,
        "integrator.dt0": dt,
        "integrator.dt_max": dt,
        "duration": steps * dt,
        **extra,
    }
    return run_scene("gyration", settings, overrides)


def perp(res) -> np.ndarray:
    tr = res.traces[0]
    return np.hypot(tr[:, 4], tr[:, 5])


def run(quick: bool = True, overrides: dict | None = None) -> CaseResult:
    cr = CaseResult("numerics", "Known numerical behaviour (exact)", "8.5")
    sec = "8.5"
    for x in (0.2, 1.0):
        s = perp(pure("euler", x, 10, overrides))
        f = exact.euler_gyration_factor(x)
        dev = float(np.max(np.abs((s[1:] / s[:-1]) / f - 1.0)))
        cr.rows.append(
            row(
                f"forward Euler, omega dt={x:g}: |v_perp| ratio per step / sqrt(1+(omega dt)^2) - 1",
                0.0,
                dev,
                1e-12,
                kind="bound",
                section=sec,
                justification="an identity of the explicit update: round-off",
            )
        )
    for x in (0.2, 0.5):
        res = pure(
            "fixed-phi",
            x,
            10,
            overrides,
            **{"integrator.phi": 1.0, "integrator.tol": 1e-15, "integrator.max_iterations": 3000},
        )
        s = perp(res)
        f = exact.euler_gyration_factor(x)
        dev = float(np.max(np.abs((s[:-1] / s[1:]) / f - 1.0))) if res.status == "done" else math.inf
        cr.rows.append(
            row(
                f"backward Euler, omega dt={x:g}: |v_perp| ratio per step * sqrt(1+(omega dt)^2) - 1",
                0.0,
                dev,
                1e-11,
                kind="bound",
                section=sec,
                justification="identity of the implicit update, iterated to round-off",
                extra={"status": res.status},
            )
        )
    for x in (0.95, 1.5):
        res = pure(
            "fixed-phi", x, 50, overrides, **{"integrator.tol": 1e-15, "integrator.max_iterations": 3000}
        )
        dev = float(np.max(np.abs(perp(res) / 5.0 - 1.0))) if res.status == "done" else math.inf
        cr.rows.append(
            row(
                f"trapezoid phi=1/2, omega dt={x:g}, 50 steps: max | |v_perp|/|v0| - 1 |",
                0.0,
                dev,
                1e-11,
                kind="bound",
                section=sec,
                justification="the trapezoid is a Cayley transform (norm-preserving): round-off",
                extra={"status": res.status},
            )
        )
    for x in (0.5, 4.8):
        res = pure("boris", x, 40, overrides)
        dev = float(np.max(np.abs(perp(res) / 5.0 - 1.0)))
        cr.rows.append(
            row(
                f"Boris, omega dt={x:g}, 40 steps: max | |v_perp|/|v0| - 1 |",
                0.0,
                dev,
                1e-12,
                kind="bound",
                section=sec,
                justification="Boris' rotation is exact in norm: round-off",
            )
        )
    # the fixed point: contracts below 1/phi, fails above
    for phi in (0.5, 1.0):
        limit = exact.iteration_limit(phi)
        for factor in (0.9, 1.1):
            x = factor * limit
            res = pure(
                "fixed-phi",
                x,
                20,
                overrides,
                **{"integrator.phi": phi, "integrator.tol": 1e-13, "integrator.max_iterations": 3000},
            )
            converged = res.status == "done"
            label = f"fixed-phi phi={phi:g}, omega dt={x:.3g} ({factor:g} x 1/phi)"
            cr.rows.append(
                row(
                    f"{label}: fixed point converges",
                    factor < 1.0,
                    converged,
                    0.0,
                    kind="match",
                    section="4, 8.5",
                    justification="contracts iff phi |omega| dt < 1: yes/no must match",
                    extra={"message": res.message},
                )
            )
            if not converged:
                m = re.search(r"contraction ratio ([0-9.eE+-]+[0-9])", res.message)
                ratio = float(m.group(1)) if m else math.nan
                cr.rows.append(
                    row(
                        f"{label}: reported contraction ratio = phi omega dt",
                        phi * x,
                        ratio,
                        5e-3,
                        section="4, 8.5",
                        justification="the Jacobi sweep scales the error by phi omega dt exactly; "
                        "the message prints 3 digits",
                    )
                )
    # the adaptive control rescues omega dt_max = 5
    dt_max = 5.0 / OMEGA
    res = run_scene(
        "gyration",
        {"field.E": [0, 0, 0], "integrator.dt0": dt_max, "integrator.dt_max": dt_max, "duration": 0.3},
        overrides,
    )
    done = res.status == "done"
    omega_dt_med = OMEGA * res.steps["dt_median"]
    drift = float(np.max(np.abs(perp(res) / 5.0 - 1.0)))
    cr.rows += [
        row(
            "adaptive-phi at omega dt_max = 5: run completes with rejected steps",
            True,
            done and res.steps["rejected"] >= 1,
            0.0,
            kind="match",
            section="4, 8.5",
            justification="the step control must cut Dt where the fixed point diverges",
            extra={"rejected": res.steps["rejected"], "accepted": res.steps["accepted"]},
        ),
        row(
            "adaptive-phi at omega dt_max = 5: median omega dt below 1/phi = 2",
            0.0,
            omega_dt_med,
            2.0,
            kind="bound",
            section="4, 8.5",
            justification="accepted steps are where the iteration contracts",
        ),
        row(
            "adaptive-phi at omega dt_max = 5: max | |v_perp|/|v0| - 1 |",
            0.0,
            drift,
            1e-3 * res.steps["accepted"],
            kind="bound",
            section="4, 8.5",
            justification=(
                f"the iteration stops at TOL = 1e-3 per step, not at round-off: TOL x "
                f"{res.steps['accepted']} accepted steps (docs/model.md §4 error floor)"
            ),
        ),
    ]
    return cr
