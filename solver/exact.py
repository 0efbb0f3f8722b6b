"""Closed-form solutions of the verification scenes [docs/model.md §8].

Pure functions of floats and arrays, no project imports: the solver's analyses and
the ``verify`` package check the numerics against these.
"""

from __future__ import annotations

import math

import numpy as np


def sliding(v0: float, mass: float, normal_force: float, mu_d: float) -> dict[str, float]:
    """8.1: a particle pressed on the wall by normal_force = qE slides from v0.

    Kinetic friction decelerates it at mu_d qE/m: it stops after T = m v0/(qE mu_d),
    having slid s = m v0^2/(2 qE mu_d).
    """
    decel = mu_d * normal_force / mass
    if decel <= 0.0:  # no friction (or no pressing force): it never stops
        return {"stop_time": math.inf, "distance": math.inf, "deceleration": decel}
    return {"stop_time": v0 / decel, "distance": v0 * v0 / (2.0 * decel), "deceleration": decel}


def sliding_distance(t: np.ndarray, v0: float, mass: float, normal_force: float, mu_d: float) -> np.ndarray:
    """s(t) = v0 t - mu_d qE t^2/(2m) before the stop, s_stop after."""
    decel = mu_d * normal_force / mass
    t = np.asarray(t, float) if decel <= 0.0 else np.minimum(np.asarray(t, float), v0 / decel)
    return v0 * t - 0.5 * decel * t * t


def spring_pair(
    v0: float, mass: float, stiffness: float, normal_force: float, mu_d: float, mu_s: float
) -> dict[str, float]:
    """8.2: two spring-bound particles sliding apart at +-v0 on the wall.

    m u'' = -2k u - mu_d qE; W = sqrt(2k/m), c = mu_d qE/(2k):
    u(t) = -c + c cos(W t) + (v0/W) sin(W t), stops first at tan(W T) = v0/(c W),
    u_max = -c + sqrt(c^2 + m v0^2/(2k)); they come back only if 2k u_max > mu_s qE.
    """
    omega = math.sqrt(2.0 * stiffness / mass)
    c = mu_d * normal_force / (2.0 * stiffness)
    if c > 0.0:
        stop = math.atan2(v0, c * omega) / omega
    else:
        stop = 0.5 * math.pi / omega
    u_max = -c + math.sqrt(c * c + mass * v0 * v0 / (2.0 * stiffness))
    return {
        "omega": omega,
        "c": c,
        "stop_time": stop,
        "u_max": u_max,
        "comes_back": bool(2.0 * stiffness * u_max > mu_s * normal_force),
    }


def spring_pair_u(
    t: np.ndarray, v0: float, mass: float, stiffness: float, normal_force: float, mu_d: float
) -> np.ndarray:
    omega = math.sqrt(2.0 * stiffness / mass)
    c = mu_d * normal_force / (2.0 * stiffness)
    t = np.asarray(t, float)
    return -c + c * np.cos(omega * t) + (v0 / omega) * np.sin(omega * t)


def gyration(t, r0, v0, q: float, mass: float, E, B) -> tuple[np.ndarray, np.ndarray]:
    """8.3: position and velocity (len(t), 3) in uniform E and B (corrected form).

    b = B/|B|, omega = q|B|/m, v_d = E x B/|B|^2, u0 = the part of v0 - v_d normal to b:
    v = v_d + (v0.b + q(E.b)t/m) b + u0 cos(wt) + (u0 x b) sin(wt),
    r = r0 + v_d t + (v0.b t + q(E.b)t^2/(2m)) b + (u0 sin(wt) + (u0 x b)(1 - cos(wt)))/w.
    """
    t = np.atleast_1d(np.asarray(t, float))[:, None]
    r0, v0, E, B = (np.asarray(a, float) for a in (r0, v0, E, B))
    bn = float(np.linalg.norm(B))
    if bn == 0.0:
        a = q * E / mass
        return r0 + v0 * t + 0.5 * a * t * t, v0 + a * t
    b = B / bn
    omega = q * bn / mass
    v_d = np.cross(E, B) / bn**2
    w = v0 - v_d
    u0 = w - np.dot(w, b) * b
    along = np.dot(v0, b)
    acc = q * np.dot(E, b) / mass
    ub = np.cross(u0, b)
    wt = omega * t
    v = v_d + (along + acc * t) * b + u0 * np.cos(wt) + ub * np.sin(wt)
    circle = (u0 * np.sin(wt) + ub * (1.0 - np.cos(wt))) / omega
    r = r0 + v_d * t + (along * t + 0.5 * acc * t * t) * b + circle
    return r, v


def head_on(m_i: float, m_j: float, u_i: float, u_j: float, e: float) -> dict[str, float]:
    """8.4: post-collision normal velocities, u_j' - u_i' = -e (u_j - u_i), momentum kept.

    Energy lost: (1 - e^2) mu (u_i - u_j)^2 / 2 with mu = m_i m_j/(m_i + m_j).
    """
    total = m_i + m_j
    ui = (m_i * u_i + m_j * u_j - m_j * e * (u_i - u_j)) / total
    uj = (m_i * u_i + m_j * u_j + m_i * e * (u_i - u_j)) / total
    mu = m_i * m_j / total
    return {"u_i": ui, "u_j": uj, "energy_loss": 0.5 * (1.0 - e * e) * mu * (u_i - u_j) ** 2}


def restitution(dv: float, e0: float, e_min: float, v_star: float) -> float:
    """e = max(e0 (1 - dv/v_star), e_min) [docs/model.md §3] (readable duplicate for checks)."""
    return max(e0 * (1.0 - abs(dv) / v_star), e_min)
