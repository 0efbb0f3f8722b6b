"""Near-field pair law and linear spring [MODEL.md 2], with their potentials [9]."""

from __future__ import annotations

import math

from ..jit import jit


@jit
def pair_force(d: float, alpha1: float, beta1: float, alpha2: float, beta2: float) -> float:
    """Signed magnitude alpha1 d^-beta1 - alpha2 d^-beta2 (N) along n_ij = (r_j - r_i)/d.

    Positive pulls i towards j. d in m, d > 0. With alpha1 = 0.5, beta1 = 1,
    alpha2 = 0.25, beta2 = 2 it vanishes at d = 0.5, repels closer, attracts farther.
    """
    return alpha1 * d ** (-beta1) - alpha2 * d ** (-beta2)


@jit
def term_potential(d: float, alpha: float, beta: float) -> float:
    """Potential (J) stored by a pulling term alpha d^-beta: alpha d^(1-beta)/(1-beta), or alpha ln d."""
    if beta == 1.0:
        return alpha * math.log(d)
    return alpha * d ** (1.0 - beta) / (1.0 - beta)


@jit
def pair_potential(d: float, alpha1: float, beta1: float, alpha2: float, beta2: float) -> float:
    """U(d) with dU/dd = pair_force(d): the attractive term minus the repulsive one."""
    return term_potential(d, alpha1, beta1) - term_potential(d, alpha2, beta2)


@jit
def spring_force(d: float, stiffness: float, rest_length: float) -> float:
    """k (d - L0) (N) along n_ij: a stretched spring pulls i towards j [MODEL.md 8.2]."""
    return stiffness * (d - rest_length)


@jit
def spring_potential(d: float, stiffness: float, rest_length: float) -> float:
    """k (d - L0)^2 / 2 (J)."""
    return 0.5 * stiffness * (d - rest_length) ** 2
