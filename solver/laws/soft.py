"""Soft contacts [docs/model.md §10]: a linear spring-dashpot normal force with its damping
chosen to give the restitution law's e, and Cundall-Strack friction.

Normal, for an overlap delta > 0 (pair: a_i + a_j - d; wall: the sphere's penetration)
and its rate delta' (the normal closing speed):

    F_n = max(0, k_n delta + c_n delta'),   c_n = 2 zeta sqrt(k_n m_eff)

The clip at zero (a contact never pulls) changes the restitution: the spheres separate
when the force reaches zero, before the overlap does, at the speed they have then. For
the clipped model e depends on zeta alone, in closed form (:func:`clipped_restitution`,
as Schwager and Poeschel 2007), and :func:`damping_ratio` inverts it, so a contact gets
exactly the e of the restitution law at its approach speed.

Tangential (Cundall and Strack 1979): the tangential displacement xi accumulated over the
contact, F_t = -k_t xi - c_t v_t, held below mu_s F_n while sticking; past it the contact
slides with |F_t| = mu_d F_n (until the trial force falls below mu_d F_n) and xi is cut
back to match (:func:`coulomb`).
"""

from __future__ import annotations

import math


def clipped_restitution(zeta: float) -> float:
    """e of the clipped linear spring-dashpot with damping ratio zeta (0 <= zeta).

    In units where omega_0 = sqrt(k/m) = 1 and the approach speed is 1, the overlap is
    x(t) = exp(-zeta t) sin(w t)/w (w = sqrt(1 - zeta^2)) while the force x + 2 zeta x' is
    positive; it reaches zero at tan(w t1) = -2 zeta w / (1 - 2 zeta^2) (t1 in (0, pi/w)),
    after which the spheres move apart freely: e = -x'(t1). Overdamped (zeta > 1) the same
    with exponentials. zeta = 0 gives e = 1; e falls to 0 as zeta grows.
    """
    if zeta <= 0.0:
        return 1.0
    if abs(zeta - 1.0) < 1e-9:
        zeta = 1.0 + 1e-9
    if zeta < 1.0:
        w = math.sqrt(1.0 - zeta * zeta)
        t1 = math.atan2(-2.0 * zeta * w, 1.0 - 2.0 * zeta * zeta)
        if t1 <= 0.0:
            t1 += math.pi
        t1 /= w
        return -math.exp(-zeta * t1) * (math.cos(w * t1) - zeta / w * math.sin(w * t1))
    s = math.sqrt(zeta * zeta - 1.0)
    r1 = -zeta + s
    r2 = -zeta - s
    t1 = math.log((1.0 + 2.0 * zeta * r2) / (1.0 + 2.0 * zeta * r1)) / (r1 - r2)
    return -(r1 * math.exp(r1 * t1) - r2 * math.exp(r2 * t1)) / (r1 - r2)


def damping_ratio(e: float) -> float:
    """The damping ratio zeta at which the clipped model bounces with restitution e
    (0 < e <= 1), by bisection of :func:`clipped_restitution` (monotone) to 1e-14."""
    if e >= 1.0:
        return 0.0
    lo = 0.0
    hi = 1.0
    while clipped_restitution(hi) > e:
        hi *= 2.0
        if hi > 1.0e6:
            return hi
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if clipped_restitution(mid) > e:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-14 * hi:
            break
    return 0.5 * (lo + hi)


def unclipped_damping_ratio(e: float) -> float:
    """zeta = -ln e / sqrt(pi^2 + ln^2 e): the textbook value, right only without the clip."""
    if e >= 1.0:
        return 0.0
    ln_e = math.log(e)
    return -ln_e / math.sqrt(math.pi * math.pi + ln_e * ln_e)


def stiffness_for_overlap(m_eff: float, approach_speed: float, max_overlap: float) -> float:
    """k_n (N/m) at which an undamped impact at ``approach_speed`` (m/s) reaches the overlap
    ``max_overlap`` (m): k_n = m_eff (v / delta_max)^2 [docs/model.md §10]."""
    return m_eff * (approach_speed / max_overlap) ** 2


def contact_time(stiffness: float, m_eff: float, zeta: float) -> float:
    """t_c = pi / (omega_0 sqrt(1 - zeta^2)) (s), omega_0 = sqrt(k_n / m_eff): the
    duration of an unclipped damped contact (the clipped one ends earlier)."""
    omega0 = math.sqrt(stiffness / m_eff)
    return math.pi / (omega0 * math.sqrt(max(1.0 - zeta * zeta, 1e-300)))


def normal_force(overlap: float, overlap_rate: float, stiffness: float, damping: float) -> float:
    """F_n = max(0, k_n delta + c_n delta') (N), repulsive along the normal."""
    return max(0.0, stiffness * overlap + damping * overlap_rate)


def coulomb(fx: float, fy: float, fz: float, normal: float, mu: float) -> tuple[float, float, float, bool]:
    """The tangential trial force (fx, fy, fz) limited to mu F_n: (force, limited?)."""
    f = math.sqrt(fx * fx + fy * fy + fz * fz)
    limit = mu * normal
    if f > limit:
        s = limit / f if f > 0.0 else 0.0
        return fx * s, fy * s, fz * s, True
    return fx, fy, fz, False
