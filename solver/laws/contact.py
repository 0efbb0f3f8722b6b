"""Impulsive contact laws [docs/model.md §3]: restitution, normal impulse, stick/slip.

Conventions: n points from i to j (for the wall, from the particle into the wall);
the closing speed c = (v_i - v_j) . n is positive when the pair approaches; the
relative smooth push A = (F_i/m_i - F_j/m_j) . n is positive when the smooth
forces press the pair together; mu_red = 1/(1/m_i + 1/m_j) (the wall: m_j = inf).
A normal impulse P >= 0 acts as -P n on i and +P n on j.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


def restitution(dv: float, e0: float, e_min: float, v_star: float) -> float:
    """e = max(e0 (1 - dv/v_star), e_min) with dv = |u_j - u_i| (m/s) [docs/model.md §3].

    A constant coefficient is e0 with v_star = inf (and e_min <= e0).
    """
    return max(e0 * (1.0 - abs(dv) / v_star), e_min)


@dataclass(frozen=True)
class RestitutionLaw:
    """The restitution law of a scene, resolved once: e(dv) = max(e0 (1 - dv/v_star), e_min).

    A constant coefficient e is ``RestitutionLaw(e, e, inf)``. The scene builds it
    (``Contact.restitution_law``), the sweep's restitution axis writes it, and the solver
    and the closed forms evaluate it; nothing else decides what "constant" means.
    """

    e0: float
    e_min: float
    v_star: float

    @classmethod
    def resolve(cls, kind: str, e0: float, e_min: float, v_star: float) -> RestitutionLaw:
        """``kind = "velocity"``: the law as given; ``"constant"``: e = e0 at every speed."""
        if kind == "constant":
            return cls(e0, e0, math.inf)
        return cls(e0, e_min, v_star)

    @property
    def constant(self) -> bool:
        return math.isinf(self.v_star)

    def coefficient(self, dv: float) -> float:
        """e at the normal approach speed dv (m/s)."""
        return restitution(dv, self.e0, self.e_min, self.v_star)


def paper_normal_impulse(c: float, a_push: float, mu_red: float, e: float, dt_collision: float) -> float:
    """The paper's repulsive impulse P = mu_red ((1 + e) c + A delta_t) [eqs 3.1-3.15].

    Equivalent to u_i' = (m_i u_i + m_j (u_j - e (u_i - u_j)) + (Ebar_in + Ebar_jn) dt)/(m_i+m_j).
    """
    return mu_red * ((1.0 + e) * c + a_push * dt_collision)


def load_carrying_impulse(
    c: float, a_push: float, mu_red: float, e: float, dt: float, dt_collision: float
) -> float:
    """Impulse that carries a resting load [docs/model.md §3, failure 1], clipped at 0.

    P = mu_red (c + A dt + max(0, e c - A (dt - delta_t))): the paper's impulse when the
    rebound e c outlasts the push over the rest of the step, otherwise the pair ends
    the step at zero closing speed. The split rule reaches the same impulse as the sum of
    its two phases (:func:`bounce_speed` is the impulsive phase's target).
    """
    return max(0.0, mu_red * (c + a_push * dt + max(0.0, e * c - a_push * (dt - dt_collision))))


def bounce_speed(c: float, a_push: float, e: float, dt: float, dt_collision: float) -> float:
    """Separation speed (m/s) an impact leaves after the push has acted over the step.

    max(0, e c - max(A, 0) (dt - delta_t)): the part of the rebound that survives
    (the ``split`` rule's impulsive target, -bounce_speed, docs/model.md §4).
    """
    return max(0.0, e * c - max(a_push, 0.0) * (dt - dt_collision))


def sticks(stick_impulse: float, normal_impulse: float, mu: float) -> bool:
    """The static test of docs/model.md §3: the pair sticks when |J_stick| <= mu |J_n|."""
    return stick_impulse <= mu * normal_impulse


def stick_or_slip(jt: float, jn: float, mu_static: float, mu_dynamic: float, sliding: bool) -> float:
    """Tangential impulse magnitude (N s) given the stick impulse jt and normal jn.

    Sticks (returns jt) when jt <= mu jn with mu = mu_s, or mu_d for a contact that is
    already sliding (kinetic until it stops, docs/model.md §3 failure 3); otherwise slips
    with mu_d |jn|.
    """
    mu = mu_dynamic if sliding else mu_static
    if sticks(abs(jt), abs(jn), mu):
        return jt
    return math.copysign(mu_dynamic * abs(jn), jt)


def cone_limit(qx: float, qy: float, qz: float, limit: float) -> tuple[float, float, float]:
    """The friction impulse (qx, qy, qz) projected onto the cone |q| <= limit = mu P."""
    q = math.sqrt(qx * qx + qy * qy + qz * qz)
    if q > limit:
        s = limit / q
        return qx * s, qy * s, qz * s
    return qx, qy, qz
