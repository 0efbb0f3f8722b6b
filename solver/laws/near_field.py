"""Near-field pair law and linear spring [docs/model.md §2], with their potentials [9].

Two forms of the pair law: the signed magnitude ``pair_force(d)`` along n_ij, and the
coefficient forms ``pair_coefficient*(r2)`` with F_i = s (r_j - r_i), as functions of
r2 = d^2, which is what the all-pairs kernels evaluate (no division by d of their own).
"""

from __future__ import annotations

import math


def pair_force(d: float, alpha1: float, beta1: float, alpha2: float, beta2: float) -> float:
    """Signed magnitude alpha1 d^-beta1 - alpha2 d^-beta2 (N) along n_ij = (r_j - r_i)/d.

    Positive pulls i towards j. d in m, d > 0. With alpha1 = 0.5, beta1 = 1,
    alpha2 = 0.25, beta2 = 2 it vanishes at d = 0.5, repels closer, attracts farther.
    """
    return alpha1 * d ** (-beta1) - alpha2 * d ** (-beta2)


def pair_coefficient_b12(r2: float, alpha1: float, alpha2: float) -> float:
    """s with F_i = s (r_j - r_i) for beta1 = 1, beta2 = 2 (N/m); r2 = d^2 in m^2.

    s = (alpha1 / d - alpha2 / d^2) / d = (alpha1 d - alpha2) / (r2 d): one sqrt, one
    division, no ``pow``.
    """
    d = math.sqrt(r2)
    return (alpha1 * d - alpha2) / (r2 * d)


def pair_coefficient(r2: float, alpha1: float, beta1: float, alpha2: float, beta2: float) -> float:
    """s with F_i = s (r_j - r_i) for any exponents (N/m): alpha1 r2^p1 - alpha2 r2^p2,
    p = -(beta + 1)/2 (two ``pow``; 10-20x slower than :func:`pair_coefficient_b12`)."""
    return alpha1 * r2 ** (-0.5 * (beta1 + 1.0)) - alpha2 * r2 ** (-0.5 * (beta2 + 1.0))


def term_potential(d: float, alpha: float, beta: float) -> float:
    """Potential (J) stored by a pulling term alpha d^-beta: alpha d^(1-beta)/(1-beta), or alpha ln d."""
    if beta == 1.0:
        return alpha * math.log(d)
    return alpha * d ** (1.0 - beta) / (1.0 - beta)


def term_potential_r2(r2: float, alpha: float, beta: float) -> float:
    """:func:`term_potential` as a function of r2 = d^2 (what the energy kernel has)."""
    if beta == 1.0:
        return 0.5 * alpha * math.log(r2)
    return alpha * r2 ** (0.5 * (1.0 - beta)) / (1.0 - beta)


def pair_potential(d: float, alpha1: float, beta1: float, alpha2: float, beta2: float) -> float:
    """U(d) with dU/dd = pair_force(d): the attractive term minus the repulsive one."""
    return term_potential(d, alpha1, beta1) - term_potential(d, alpha2, beta2)


def augment_coefficient(d: float, alpha_a: float, beta_a: float) -> float:
    """s with F_i = s (r_j - r_i) for the short-range augmentation alpha_a d^beta_a n_ij
    [docs/model.md §2, paper 3.3], applied only where d <= (a_i + a_j) delta_a."""
    return alpha_a * d ** (beta_a - 1.0)


def augment_potential(d: float, d_cut: float, alpha_a: float, beta_a: float) -> float:
    """Potential (J) of the augmentation, zero at and beyond its range d_cut = (a_i + a_j)
    delta_a and continuous there: alpha_a (d^(beta_a+1) - d_cut^(beta_a+1))/(beta_a+1)
    inside (alpha_a ln(d/d_cut) for beta_a = -1), so dU/dd = alpha_a d^beta_a, the pull."""
    if d > d_cut:
        return 0.0
    if beta_a == -1.0:
        return alpha_a * math.log(d / d_cut)
    return alpha_a * (d ** (beta_a + 1.0) - d_cut ** (beta_a + 1.0)) / (beta_a + 1.0)


def spring_force(d: float, stiffness: float, rest_length: float) -> float:
    """k (d - L0) (N) along n_ij: a stretched spring pulls i towards j [docs/model.md §8.2]."""
    return stiffness * (d - rest_length)


def spring_potential(d: float, stiffness: float, rest_length: float) -> float:
    """k (d - L0)^2 / 2 (J)."""
    return 0.5 * stiffness * (d - rest_length) ** 2


# --------------------------------------------------------------------------- tree nodes
# A node of the near-field tree [docs/model.md §2.6] holds n particles with centroid c
# and second moments Q_ab = sum_j (r_j - c)_a (r_j - c)_b (about c, not traceless). For a
# particle at offset x = r_i - c, D = |x|, the potential of one pulling term alpha d^-beta,
# Phi(r_i) = sum_j phi(|r_i - r_j|), expands as n phi(D) + Q_ab H_ab(x) / 2 (the dipole
# vanishes about the centroid) with the Hessian H_ab = A delta_ab + B x_a x_b,
# A = alpha D^-(beta+1), B = -(beta+1) alpha D^-(beta+3); the force is -grad Phi.


def node_force(
    x: float,
    y: float,
    z: float,
    n: float,
    qxx: float,
    qxy: float,
    qxz: float,
    qyy: float,
    qyz: float,
    qzz: float,
    alpha: float,
    beta: float,
) -> tuple[float, float, float]:
    """Force (N) on a particle at offset (x, y, z) = r_i - c (m) from a node of n
    particles with second moments Q (m^2), for one pulling term alpha d^-beta, to
    quadrupole order:

        F = -n alpha D^-(beta+1) x
            + (beta+1) alpha D^-(beta+3) / 2 [x tr Q + 2 Q x - (beta+3) x (x.Q.x) / D^2]

    The monopole pulls i towards c. Valid for D well outside the node (D > its radius
    b_max; the truncation error falls as (b_max / D)^3 relative to the monopole).
    """
    r2 = x * x + y * y + z * z
    a = alpha * r2 ** (-0.5 * (beta + 1.0))
    qx = qxx * x + qxy * y + qxz * z
    qy = qxy * x + qyy * y + qyz * z
    qz = qxz * x + qyz * y + qzz * z
    xqx = x * qx + y * qy + z * qz
    trace = qxx + qyy + qzz
    c = 0.5 * (beta + 1.0) * a / r2
    radial = -n * a + c * (trace - (beta + 3.0) * xqx / r2)
    return radial * x + 2.0 * c * qx, radial * y + 2.0 * c * qy, radial * z + 2.0 * c * qz


def node_force_b12(
    x: float,
    y: float,
    z: float,
    n: float,
    qxx: float,
    qxy: float,
    qxz: float,
    qyy: float,
    qyz: float,
    qzz: float,
    alpha1: float,
    alpha2: float,
) -> tuple[float, float, float]:
    """:func:`node_force` of the attraction (alpha1, beta = 1) minus the repulsion
    (alpha2, beta = 2), with u = 1/D and no ``pow``:

        F = -n (alpha1 u^2 - alpha2 u^3) x + (a - b)(x tr Q + 2 Q x) - (4 a - 5 b) u^2 (x.Q.x) x,
        a = alpha1 u^4,  b = 3 alpha2 u^5 / 2.
    """
    r2 = x * x + y * y + z * z
    u = 1.0 / math.sqrt(r2)
    u2 = u * u
    a = alpha1 * u2 * u2
    b = 1.5 * alpha2 * u2 * u2 * u
    qx = qxx * x + qxy * y + qxz * z
    qy = qxy * x + qyy * y + qyz * z
    qz = qxz * x + qyz * y + qzz * z
    xqx = x * qx + y * qy + z * qz
    trace = qxx + qyy + qzz
    radial = -n * (alpha1 - alpha2 * u) * u2 + (a - b) * trace - (4.0 * a - 5.0 * b) * u2 * xqx
    quad = 2.0 * (a - b)
    return radial * x + quad * qx, radial * y + quad * qy, radial * z + quad * qz


def node_potential(
    x: float,
    y: float,
    z: float,
    n: float,
    qxx: float,
    qxy: float,
    qxz: float,
    qyy: float,
    qyz: float,
    qzz: float,
    alpha: float,
    beta: float,
) -> float:
    """Potential (J) at offset (x, y, z) = r_i - c of a node of n particles, one pulling
    term alpha d^-beta, to quadrupole order: n phi(D) + (A tr Q + B x.Q.x) / 2 with
    phi = :func:`term_potential_r2`, A = alpha D^-(beta+1), B = -(beta+1) alpha D^-(beta+3)."""
    r2 = x * x + y * y + z * z
    a = alpha * r2 ** (-0.5 * (beta + 1.0))
    xqx = qxx * x * x + qyy * y * y + qzz * z * z + 2.0 * (qxy * x * y + qxz * x * z + qyz * y * z)
    return n * term_potential_r2(r2, alpha, beta) + 0.5 * (
        a * (qxx + qyy + qzz) - (beta + 1.0) * a * xqx / r2
    )


def node_potential_b12(
    x: float,
    y: float,
    z: float,
    n: float,
    qxx: float,
    qxy: float,
    qxz: float,
    qyy: float,
    qyz: float,
    qzz: float,
    alpha1: float,
    alpha2: float,
) -> float:
    """:func:`node_potential` of the attraction (alpha1, beta = 1) minus the repulsion
    (alpha2, beta = 2) with u = 1/D and one logarithm, no ``pow``:

        n (alpha1 ln D + alpha2 u)
        + [(alpha1 u^2 - alpha2 u^3) tr Q - (2 alpha1 u^4 - 3 alpha2 u^5) x.Q.x] / 2
    """
    r2 = x * x + y * y + z * z
    u = 1.0 / math.sqrt(r2)
    u2 = u * u
    xqx = qxx * x * x + qyy * y * y + qzz * z * z + 2.0 * (qxy * x * y + qxz * x * z + qyz * y * z)
    a = (alpha1 - alpha2 * u) * u2
    b = (2.0 * alpha1 - 3.0 * alpha2 * u) * u2 * u2
    return n * (0.5 * alpha1 * math.log(r2) + alpha2 * u) + 0.5 * (a * (qxx + qyy + qzz) - b * xqx)


def pair_potential_b12_r2(r2: float, alpha1: float, alpha2: float) -> float:
    """:func:`pair_potential` for beta1 = 1, beta2 = 2 as a function of r2 = d^2:
    alpha1 ln d + alpha2 / d (one logarithm and one square root, no ``pow``)."""
    return 0.5 * alpha1 * math.log(r2) + alpha2 / math.sqrt(r2)
