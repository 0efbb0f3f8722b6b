"""Per-particle force kernels: Lorentz force, wall penalty, springs, energies.

Arrays: positions R, velocities V and forces F have shape (3, N) (rows x, y, z,
each contiguous, so the loops vectorise); charge, radius, mass have shape (N,).
Force kernels ADD into F. Units: SI (N, m, m/s, C, N/C, T).
"""

from __future__ import annotations

import math

import numpy as np

from ..laws import lorentz, near_field, wall
from .jit import jit, law

_in_field_region = law(lorentz.in_field_region)
_electric_force = law(lorentz.electric_force)
_magnetic_force = law(lorentz.magnetic_force)
_electric_potential = law(lorentz.electric_potential)
_penetration = law(wall.penetration)
_penalty_force = law(wall.penalty_force)
_penalty_energy = law(wall.penalty_energy)
_spring_force = law(near_field.spring_force)
_spring_potential = law(near_field.spring_potential)


@jit
def field_mask(R, x_from, mask):
    """mask[i] = 1.0 where x_i >= x_from (inside the E region), else 0.0 [docs/model.md §7]."""
    x = R[0]
    for i in range(x.size):
        mask[i] = _in_field_region(x[i], x_from)


@jit
def electric_force(charge, mask, ex, ey, ez, F):
    """F_i += q_i E mask_i: the electric part of q (E + v x B) [docs/model.md §2]."""
    for i in range(charge.size):
        fx, fy, fz = _electric_force(charge[i], mask[i], ex, ey, ez)
        F[0, i] += fx
        F[1, i] += fy
        F[2, i] += fz


@jit
def magnetic_force(charge, V, bx, by, bz, F):
    """F_i += q_i v_i x B (uniform B) [docs/model.md §2]."""
    for i in range(charge.size):
        fx, fy, fz = _magnetic_force(charge[i], V[0, i], V[1, i], V[2, i], bx, by, bz)
        F[0, i] += fx
        F[1, i] += fy
        F[2, i] += fz


@jit
def wall_penalty(R, radius, wall_x, facing, stiffness, exponent, F):
    """F_x += facing K delta^beta for particles that penetrate the wall by delta > 0."""
    x = R[0]
    for i in range(x.size):
        depth = _penetration(x[i], radius[i], wall_x, facing)
        F[0, i] += facing * _penalty_force(depth, stiffness, exponent)


@jit
def wall_penalty_energy(R, radius, wall_x, facing, stiffness, exponent):
    """(stored penalty energy (J), largest penetration (m), mean penetration of those > 0)."""
    x = R[0]
    energy = 0.0
    deepest = 0.0
    total = 0.0
    count = 0
    for i in range(x.size):
        depth = _penetration(x[i], radius[i], wall_x, facing)
        if depth > 0.0:
            energy += _penalty_energy(depth, stiffness, exponent)
            total += depth
            count += 1
            deepest = max(deepest, depth)
    return energy, deepest, total / max(count, 1)


@jit
def spring_forces(pair_i, pair_j, rest_length, stiffness, R, F):
    """Linear springs k (d - L0) n_ij on i and the opposite on j [docs/model.md §2, 8.2]."""
    for k in range(pair_i.size):
        i = pair_i[k]
        j = pair_j[k]
        dx = R[0, j] - R[0, i]
        dy = R[1, j] - R[1, i]
        dz = R[2, j] - R[2, i]
        d = math.sqrt(dx * dx + dy * dy + dz * dz)
        s = _spring_force(d, stiffness, rest_length[k]) / d
        F[0, i] += s * dx
        F[1, i] += s * dy
        F[2, i] += s * dz
        F[0, j] -= s * dx
        F[1, j] -= s * dy
        F[2, j] -= s * dz


@jit
def spring_energy(pair_i, pair_j, rest_length, stiffness, R):
    total = 0.0
    for k in range(pair_i.size):
        i = pair_i[k]
        j = pair_j[k]
        d = math.sqrt((R[0, j] - R[0, i]) ** 2 + (R[1, j] - R[1, i]) ** 2 + (R[2, j] - R[2, i]) ** 2)
        total += _spring_potential(d, stiffness, rest_length[k])
    return total


@jit
def electric_energy(R, charge, ex, ey, ez, x_from):
    """Field potential -q E . (r - r_edge) inside the region x >= x_from, 0 outside [docs/model.md §9].

    Continuous at the edge for E along x (the region's normal); with ``x_from = -inf``
    (E everywhere) it is -q E . r.
    """
    total = 0.0
    for i in range(charge.size):
        total += _electric_potential(charge[i], R[0, i], R[1, i], R[2, i], ex, ey, ez, x_from)
    return total


@jit
def kinetic_energy(V, mass):
    total = 0.0
    for i in range(mass.size):
        total += 0.5 * mass[i] * (V[0, i] ** 2 + V[1, i] ** 2 + V[2, i] ** 2)
    return total


@jit
def all_finite(A):
    """True when no entry is NaN or infinite (checked outside the fast-math kernels' logic)."""
    for v in A.ravel():
        if not np.isfinite(v):
            return False
    return True
