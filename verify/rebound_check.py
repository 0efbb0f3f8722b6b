"""REBOUND as an independent integrator of the smooth (between-contact) problems.

Each problem is integrated by REBOUND's IAS15 (15th order, adaptive, accurate to
round-off for smooth forces) with the forces written here in NumPy and passed
through ``sim.additional_forces`` with ``sim.force_is_velocity_dependent = 1`` and
``sim.gravity = "none"``; nothing of the solver is used, so agreement is a real check.

* gyration: a = q (E + v x B)/m [docs/model.md §8.3];
* sliding: while the particle slides the wall's normal force cancels qE and the
  friction is the known kinetic force -mu_d qE v0_hat (direction of the initial
  velocity; valid until the stop, found as the zero crossing of v . v0_hat) [8.1];
* the spring pair: k (d - L0) n_ij plus the same kinetic friction on each particle
  until the relative velocity first vanishes [8.2];
* a contact-free cluster under the near-field law and the Lorentz force [2];
* REBOUND's own hard-sphere collision (``collision = "direct"``, ``collision_resolve
  = "hardsphere"``) with ``coefficient_of_restitution`` set to the law of docs/model.md §3,
  against the solver's head-on case [8.4].

Units are SI; REBOUND's G is irrelevant (no gravity).
"""

from __future__ import annotations

import ctypes
import math
import time
from collections.abc import Callable

import numpy as np
import rebound

_DOUBLES = ctypes.sizeof(rebound.Particle) // 8  # x y z vx vy vz ax ay az m r ...


def _view(simc) -> np.ndarray:
    """(N, 14) float64 view of REBOUND's particle array (x, y, z, vx, vy, vz, ax, ay, az, m, r)."""
    ptr = ctypes.cast(simc._particles, ctypes.POINTER(ctypes.c_double))
    return np.ctypeslib.as_array(ptr, shape=(simc.N, _DOUBLES))


def _simulation(
    positions,
    velocities,
    masses,
    accel: Callable[[np.ndarray, np.ndarray], np.ndarray],
    epsilon: float = 1e-9,
    radii=None,
) -> rebound.Simulation:
    """An IAS15 simulation whose only force is ``accel(R, V) -> (N, 3)`` in m/s^2."""
    sim = rebound.Simulation()
    sim.gravity = "none"
    sim.integrator = "ias15"
    sim.integrator.epsilon = epsilon
    for k, (r, v, m) in enumerate(zip(positions, velocities, masses, strict=True)):
        sim.add(
            m=float(m),
            x=float(r[0]),
            y=float(r[1]),
            z=float(r[2]),
            vx=float(v[0]),
            vy=float(v[1]),
            vz=float(v[2]),
            r=0.0 if radii is None else float(radii[k]),
        )

    def force(sim_pointer):
        a = _view(sim_pointer.contents)
        a[:, 6:9] += accel(a[:, 0:3], a[:, 3:6])

    sim.additional_forces = force
    sim.force_is_velocity_dependent = 1
    return sim


def _states(sim, times) -> np.ndarray:
    """(len(times), N, 6) positions and velocities at the requested times (exact finish)."""
    out = np.empty((len(times), sim.N, 6))
    for k, t in enumerate(times):
        if t > sim.t:
            sim.integrate(float(t), exact_finish_time=1)
        out[k] = _view(sim)[:, 0:6]
    return out


def _first_zero(make, g, t_hi: float, samples: int = 400, iterations: int = 60) -> float:
    """First t in (0, t_hi] where g(state) changes sign, by sampling then bisection."""
    sim = make()
    times = np.linspace(0.0, t_hi, samples + 1)[1:]
    lo = 0.0
    hi = None
    for t in times:
        sim.integrate(float(t), exact_finish_time=1)
        if g(_view(sim)) <= 0.0:
            hi = float(t)
            break
        lo = float(t)
    if hi is None:
        return math.nan
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        s = make()
        s.integrate(mid, exact_finish_time=1)
        if g(_view(s)) > 0.0:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-15 * hi:
            break
    return 0.5 * (lo + hi)


# ---------------------------------------------------------------- 8.3 gyration


def gyration(r0, v0, q: float, mass: float, E, B, times, epsilon: float = 1e-9) -> dict:
    """Positions/velocities (len(times), 3) of one charge in uniform E, B by IAS15."""
    E = np.asarray(E, float)
    B = np.asarray(B, float)

    def accel(R, V):
        return q * (E + np.cross(V, B)) / mass

    t0 = time.perf_counter()
    sim = _simulation([r0], [v0], [mass], accel, epsilon)
    st = _states(sim, times)
    return {
        "r": st[:, 0, 0:3],
        "v": st[:, 0, 3:6],
        "seconds": time.perf_counter() - t0,
        "steps": int(sim.steps_done),
    }


# ---------------------------------------------------------------- 8.1 sliding


def sliding(v0, mass: float, normal_force: float, mu_d: float, times, epsilon: float = 1e-9) -> dict:
    """The sliding phase of 8.1: a = -mu_d qE v0_hat/m on the wall, until v . v0_hat = 0.

    Returns the stop time (s), the distance slid (m) and s(t) at ``times`` (frozen at the
    stop distance after the stop, as a stuck particle stays).
    """
    v0 = np.asarray(v0, float)
    speed = float(np.linalg.norm(v0))
    e = v0 / speed
    decel = mu_d * normal_force / mass

    def accel(R, V):
        return np.broadcast_to(-decel * e, R.shape)

    def make():
        return _simulation([[0.0, 0.0, 0.0]], [v0], [mass], accel, epsilon)

    t0 = time.perf_counter()
    guess = speed / decel if decel > 0 else float(times[-1])
    stop = _first_zero(make, lambda a: float(a[0, 3:6] @ e), 1.5 * guess)
    sim = make()
    sim.integrate(stop, exact_finish_time=1)
    distance = float(_view(sim)[0, 0:3] @ e)
    before = np.asarray(times, float)[np.asarray(times) < stop]
    s = np.full(len(times), distance)
    if before.size:
        st = _states(make(), before)
        s[: before.size] = st[:, 0, 0:3] @ e
    return {"stop_time": stop, "distance": distance, "s": s, "seconds": time.perf_counter() - t0}


# ---------------------------------------------------------------- 8.2 spring pair


def spring_pair(
    positions,
    velocities,
    mass: float,
    stiffness: float,
    rest: float,
    normal_force: float,
    mu_d: float,
    times,
    epsilon: float = 1e-9,
) -> dict:
    """Two particles joined by k (d - L0) n_ij, each braked by -mu_d qE v_i0_hat while they
    slide apart; u = (d - L0)/2. Returns the first stop (s), u_max (m) and u(times)
    up to the stop (NaN after it)."""
    P = np.asarray(positions, float)
    V = np.asarray(velocities, float)
    dirs = V / np.linalg.norm(V, axis=1)[:, None]
    decel = mu_d * normal_force / mass
    rel0 = V[1] - V[0]
    e_rel = rel0 / np.linalg.norm(rel0)

    def accel(R, W):
        d = R[1] - R[0]
        dist = float(np.linalg.norm(d))
        n = d / dist
        f = stiffness * (dist - rest) * n  # on 0, towards 1 when stretched
        return np.array([f / mass, -f / mass]) - decel * dirs

    def make():
        return _simulation(P, V, [mass, mass], accel, epsilon)

    def u_of(a):
        return 0.5 * (float(np.linalg.norm(a[1, 0:3] - a[0, 0:3])) - rest)

    t0 = time.perf_counter()
    omega = math.sqrt(2.0 * stiffness / mass)
    stop = _first_zero(make, lambda a: float((a[1, 3:6] - a[0, 3:6]) @ e_rel), 0.5 * math.pi / omega * 1.05)
    sim = make()
    sim.integrate(stop, exact_finish_time=1)
    u_max = u_of(_view(sim))
    times = np.asarray(times, float)
    u = np.full(times.size, math.nan)
    before = times[times <= stop]
    if before.size:
        st = _states(make(), before)
        u[: before.size] = 0.5 * (np.linalg.norm(st[:, 1, 0:3] - st[:, 0, 0:3], axis=1) - rest)
    return {"stop_time": stop, "u_max": u_max, "u": u, "seconds": time.perf_counter() - t0}


# ---------------------------------------------------------------- contact-free cluster


def near_field_accel(
    R: np.ndarray, masses: np.ndarray, alpha1: float, beta1: float, alpha2: float, beta2: float
) -> np.ndarray:
    """(N, 3) accelerations of the pair law sum_j (alpha1 d^-beta1 - alpha2 d^-beta2) n_ij / m_i."""
    diff = R[None, :, :] - R[:, None, :]  # [i, j] = r_j - r_i
    d = np.sqrt((diff * diff).sum(axis=2))
    np.fill_diagonal(d, 1.0)
    coef = (alpha1 * d**-beta1 - alpha2 * d**-beta2) / d
    np.fill_diagonal(coef, 0.0)
    return (coef[:, :, None] * diff).sum(axis=1) / masses[:, None]


def cluster(
    positions,
    velocities,
    masses,
    charges,
    law: dict,
    E,
    B,
    t_end: float,
    epsilon: float = 1e-9,
    samples: int = 20,
    fixed_dt: float | None = None,
) -> dict:
    """A contact-free cluster under the near-field law and q (E + v x B), by IAS15.

    ``fixed_dt``: IAS15 at that constant step (epsilon = 0) instead of adaptive steps, a
    different path to the same answer (used to confirm the reference). Returns the final
    positions/velocities (N, 3), the smallest pair distance seen at ``samples`` times (m),
    the wall time and REBOUND's step count.
    """
    m = np.asarray(masses, float)
    q = np.asarray(charges, float)
    E = np.asarray(E, float)
    B = np.asarray(B, float)
    a1, b1, a2, b2 = law["alpha1"], law["beta1"], law["alpha2"], law["beta2"]

    def accel(R, V):
        acc = near_field_accel(R, m, a1, b1, a2, b2)
        return acc + (q[:, None] * (E[None, :] + np.cross(V, B))) / m[:, None]

    t0 = time.perf_counter()
    sim = _simulation(positions, velocities, m, accel, 0.0 if fixed_dt else epsilon)
    if fixed_dt:
        sim.dt = fixed_dt
    dmin = math.inf
    for t in np.linspace(0.0, t_end, samples + 1)[1:]:
        sim.integrate(float(t), exact_finish_time=1)
        R = _view(sim)[:, 0:3]
        d = np.linalg.norm(R[None] - R[:, None], axis=2)
        np.fill_diagonal(d, np.inf)
        dmin = min(dmin, float(d.min()))
    a = _view(sim)
    return {
        "positions": a[:, 0:3].copy(),
        "velocities": a[:, 3:6].copy(),
        "min_distance": dmin,
        "seconds": time.perf_counter() - t0,
        "steps": int(sim.steps_done),
    }


# ---------------------------------------------------------------- 8.4 hard spheres


def head_on(
    m_i: float,
    m_j: float,
    a_i: float,
    a_j: float,
    x_i: float,
    x_j: float,
    u_i: float,
    u_j: float,
    e_law: Callable[[float], float],
    dt: float = 1e-5,
    t_end: float | None = None,
) -> dict:
    """REBOUND's hard-sphere collision of two spheres on the x axis (leapfrog, direct search).

    ``coefficient_of_restitution`` is called by REBOUND with the relative speed of the
    pair; it returns ``e_law(v)``. Returns the final x velocities and REBOUND's collision
    count (it counts every overlap it resolves).
    """
    sim = rebound.Simulation()
    sim.gravity = "none"
    sim.integrator = "leapfrog"
    sim.dt = dt
    sim.collision = "direct"
    sim.collision_resolve = "hardsphere"
    calls = []

    def cor(sim_pointer, v):
        calls.append(v)
        return float(e_law(v))

    sim.coefficient_of_restitution = cor
    sim.add(m=m_i, r=a_i, x=x_i, vx=u_i)
    sim.add(m=m_j, r=a_j, x=x_j, vx=u_j)
    gap = (x_j - x_i) - (a_i + a_j)
    if t_end is None:
        t_end = 2.0 * gap / max(u_i - u_j, 1e-300) + 20 * dt
    sim.integrate(t_end)
    a = _view(sim)
    return {
        "u_i": float(a[0, 3]),
        "u_j": float(a[1, 3]),
        "calls": len(calls),
        "speeds": [float(v) for v in calls],
    }
