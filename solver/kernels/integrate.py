"""Per-particle update kernels of the integrators [docs/model.md §4, 5].

Shapes: R, V, F, W (3, N); inv_mass (N,). Units: m, m/s, N, s.
"""

from __future__ import annotations

import math

from .jit import jit


@jit
def phi_update(R_start, V_stream, W, F_start, F_iter, inv_mass, dt, phi, R_prev, R_new, V_new):
    """One fixed-point iteration of the generalized trapezoidal rule.

        V_new = W + dt/m (phi F_iter + (1 - phi) F_start)
        R_new = R_start + dt (phi V_new + (1 - phi) V_stream)

    W is the velocity after the impulses (split: v+ + J_load/m; paper: v^L + J/m),
    V_stream the velocity that streams with weight 1 - phi (split: v+; paper: v^L).
    Returns (sum_i |R_new - R_prev|, sum_i |R_new - R_start|, sum_i |R_new|): the
    numerator and denominator of the error measure err_K and a round-off scale.
    """
    change = 0.0
    travel = 0.0
    scale = 0.0
    c1 = 1.0 - phi
    for i in range(inv_mass.size):
        h = dt * inv_mass[i]
        d_change = 0.0
        d_travel = 0.0
        d_scale = 0.0
        for d in range(3):
            v = W[d, i] + h * (phi * F_iter[d, i] + c1 * F_start[d, i])
            r = R_start[d, i] + dt * (phi * v + c1 * V_stream[d, i])
            V_new[d, i] = v
            d_change += (r - R_prev[d, i]) ** 2
            d_travel += (r - R_start[d, i]) ** 2
            d_scale += r * r
            R_new[d, i] = r
        change += math.sqrt(d_change)
        travel += math.sqrt(d_travel)
        scale += math.sqrt(d_scale)
    return change, travel, scale


@jit
def kick(V, F, J, inv_mass, h, J_weight):
    """V += (h F + J_weight J) / m: a half kick of a Verlet/Boris step with a load impulse J."""
    for i in range(inv_mass.size):
        w = inv_mass[i]
        for d in range(3):
            V[d, i] += (h * F[d, i] + J_weight * J[d, i]) * w


@jit
def drift(R_start, V, dt, R_new):
    """R_new = R_start + dt V."""
    for i in range(V.shape[1]):
        for d in range(3):
            R_new[d, i] = R_start[d, i] + dt * V[d, i]


@jit
def drift_mean(R_start, V_a, V_b, dt, R_new):
    """R_new = R_start + dt (V_a + V_b) / 2 (the Boris drift with the chord's velocity)."""
    for i in range(V_a.shape[1]):
        for d in range(3):
            R_new[d, i] = R_start[d, i] + dt * (0.5 * (V_a[d, i] + V_b[d, i]))


@jit
def boris_rotate(V, charge, inv_mass, bx, by, bz, h):
    """Rotate V about B over a time h (Boris: t = q B h / (2m), s = 2 t / (1 + t^2)).

    Exactly norm preserving; the rotation angle is 2 atan(|q B| h / (2m)).
    """
    for i in range(inv_mass.size):
        k = 0.5 * charge[i] * inv_mass[i] * h
        tx = k * bx
        ty = k * by
        tz = k * bz
        f = 2.0 / (1.0 + tx * tx + ty * ty + tz * tz)
        sx = f * tx
        sy = f * ty
        sz = f * tz
        vx = V[0, i]
        vy = V[1, i]
        vz = V[2, i]
        px = vx + (vy * tz - vz * ty)
        py = vy + (vz * tx - vx * tz)
        pz = vz + (vx * ty - vy * tx)
        V[0, i] = vx + (py * sz - pz * sy)
        V[1, i] = vy + (pz * sx - px * sz)
        V[2, i] = vz + (px * sy - py * sx)


@jit
def kinetic_change(V_before, V_after, mass):
    """sum_i m_i (|V_after|^2 - |V_before|^2) / 2 (J)."""
    total = 0.0
    for i in range(mass.size):
        s = 0.0
        for d in range(3):
            # (a - b)(a + b), not a^2 - b^2: exactly 0 for an unchanged velocity even
            # when fast-math reassociates the sums
            s += (V_after[d, i] - V_before[d, i]) * (V_after[d, i] + V_before[d, i])
        total += 0.5 * mass[i] * s
    return total


@jit
def impulse_work(J, R_start, R_end, dt):
    """sum_i J_i . (R_end - R_start) / dt (J): the work of a load impulse spread over the step."""
    total = 0.0
    for i in range(J.shape[1]):
        for d in range(3):
            total += J[d, i] * (R_end[d, i] - R_start[d, i])
    return total / dt
