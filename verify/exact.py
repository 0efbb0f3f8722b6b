"""Closed forms for the verification [docs/model.md §3, 8], reusing ``solver.exact``.

The solver's own closed forms (8.1-8.4) are re-exported unchanged; this module adds
the ones only the verification needs: the oblique stick/slip impact, the linear
stability of each integrator on an oscillator and on gyration (8.5), and an
event-driven reference for a chain of spheres hitting the wall.
"""

from __future__ import annotations

import math

import numpy as np

from solver.exact import (  # noqa: F401  (re-exported)
    gyration,
    head_on,
    restitution,
    sliding,
    sliding_distance,
    spring_pair,
    spring_pair_u,
)


def oblique_impact(m_i: float, m_j: float, c: float, w: float, e: float, mu_s: float, mu_d: float) -> dict:
    """Oblique impact without smooth forces [docs/model.md §3, friction]; m_j = inf for the wall.

    Closing speed c > 0 along n (i towards j), tangential relative velocity w of i with
    respect to j. Normal impulse on j: P = mu (1 + e) c with mu = m_i m_j/(m_i + m_j)
    (mu = m_i for the wall). The impulse that makes the tangential velocities equal is
    J_stick = mu w; the pair sticks when J_stick <= mu_s P, i.e. w <= mu_s (1 + e) c, and
    then leaves with no relative tangential velocity; otherwise it slips with a friction
    impulse mu_d P against w. Returns the regime and the tangential velocity changes
    (of i, of j) in m/s.
    """
    mu = m_i if math.isinf(m_j) else m_i * m_j / (m_i + m_j)
    P = mu * (1.0 + e) * c
    J_stick = mu * abs(w)
    stick = J_stick <= mu_s * P
    T = J_stick if stick else mu_d * P
    dw_i = -math.copysign(T / m_i, w)
    dw_j = 0.0 if math.isinf(m_j) else math.copysign(T / m_j, w)
    return {
        "regime": "stick" if stick else "slip",
        "normal_impulse": P,
        "stick_impulse": J_stick,
        "limit": mu_s * P,
        "ratio": J_stick / (mu_s * P) if P > 0 else math.inf,
        "dw_i": dw_i,
        "dw_j": dw_j,
    }


def euler_gyration_factor(omega_dt: float) -> float:
    """One forward Euler step multiplies |v_perp| by sqrt(1 + (omega dt)^2) [docs/model.md §8.5]."""
    return math.sqrt(1.0 + omega_dt * omega_dt)


def spectral_radius(method: str, x: float, problem: str) -> float:
    """Theoretical amplification (spectral radius of one step) [docs/model.md §4, 5, 8.5].

    ``problem``: ``gyration`` (x = |omega| dt, the rotation v' = omega v x b) or
    ``oscillator`` (x = W dt, u'' = -W^2 u: the spring pair's excursion or a linear wall
    penalty). ``method``: ``phi0`` (forward Euler), ``phi1`` (backward Euler), ``phi05``
    (trapezoid: |g| = 1), ``verlet`` and ``boris`` (for gyration the Boris rotation is
    exact in norm; on an oscillator, with no B, Boris is velocity Verlet: trace 2 - x^2,
    determinant 1, stable for x <= 2). NaN where the method does not apply.
    """
    if method == "phi0":
        return math.sqrt(1.0 + x * x)
    if method == "phi1":
        return 1.0 / math.sqrt(1.0 + x * x)
    if method == "phi05":
        return 1.0
    if method in ("verlet", "boris"):
        if problem == "gyration":
            return 1.0 if method == "boris" else math.nan
        tr = 2.0 - x * x
        if abs(tr) <= 2.0:
            return 1.0
        return (abs(tr) + math.sqrt(tr * tr - 4.0)) / 2.0
    return math.nan


def iteration_limit(phi: float) -> float:
    """Largest stiffness x dt (|omega| dt or W dt) where the Jacobi fixed point contracts.

    Gyration: the iteration error is multiplied by phi |omega| dt per sweep; a spring or
    linear penalty: by (phi W dt)^2. Both contract only for x < 1/phi [docs/model.md §4].
    """
    return math.inf if phi == 0.0 else 1.0 / phi


def chain_impact(n: int, gap: float, speed: float, radius: float, e_law, max_events: int = 100000) -> dict:
    """Event-driven reference: ``n`` equal spheres in a line, ``gap`` (m) apart and from the
    wall, all moving at ``speed`` towards it [docs/model.md §3, 8.4].

    Binary collisions in time order: the wall reverses the front sphere's speed times
    e(c); two spheres exchange u_j' - u_i' = -e (u_j - u_i). Returns the final
    velocities, the number of events and the smallest time between two events (s): a
    cascade whose events crowd together is not resolved by any step size.
    """
    a = radius
    x = np.array([-a - gap - k * (2 * a + gap) for k in range(n)], float)  # wall at x = 0
    u = np.full(n, float(speed))
    t = 0.0
    gaps = []
    events = 0
    for _ in range(max_events):
        best = (math.inf, "", -1)
        if u[0] > 0:
            best = min(best, ((-a - x[0]) / u[0], "w", 0))
        for k in range(n - 1):
            c = u[k + 1] - u[k]
            if c > 0:
                best = min(best, ((x[k] - x[k + 1] - 2 * a) / c, "p", k))
        dtc, kind, k = best
        if not math.isfinite(dtc):
            break
        x = x + u * dtc
        t += dtc
        gaps.append(dtc)
        events += 1
        if kind == "w":
            u[0] = -e_law(u[0]) * u[0]
        else:
            ui, uj = u[k + 1], u[k]
            ee = e_law(ui - uj)
            mid = 0.5 * (ui + uj)
            u[k + 1] = mid - 0.5 * ee * (ui - uj)
            u[k] = mid + 0.5 * ee * (ui - uj)
    return {
        "velocities": u.tolist(),
        "events": events,
        "last_event": t,
        "min_interval": float(min(gaps[1:])) if len(gaps) > 1 else math.inf,
    }
