"""Environment force [docs/model.md §2]: F = q (E + v x B), E only inside its region."""

from __future__ import annotations

import math


def in_field_region(x: float, x_from: float) -> float:
    """1.0 where the E region (x >= x_from) holds the point, else 0.0 [docs/model.md §7]."""
    return 1.0 if x >= x_from else 0.0


def electric_force(q: float, inside: float, ex: float, ey: float, ez: float) -> tuple[float, float, float]:
    """q E (N) for a charge q (C) in E (N/C), times ``inside`` (0 or 1, :func:`in_field_region`)."""
    s = q * inside
    return s * ex, s * ey, s * ez


def magnetic_force(
    q: float, vx: float, vy: float, vz: float, bx: float, by: float, bz: float
) -> tuple[float, float, float]:
    """q v x B (N) at velocity v (m/s) in B (T); it does no work (F . v = 0)."""
    return q * (vy * bz - vz * by), q * (vz * bx - vx * bz), q * (vx * by - vy * bx)


def lorentz_force(q, ex, ey, ez, vx, vy, vz, bx, by, bz):
    """Lorentz force q (E + v x B) (N): the sum of :func:`electric_force` (inside the
    region) and :func:`magnetic_force`, as the force model adds them."""
    e = electric_force(q, 1.0, ex, ey, ez)
    m = magnetic_force(q, vx, vy, vz, bx, by, bz)
    return e[0] + m[0], e[1] + m[1], e[2] + m[2]


def electric_potential(
    q: float, x: float, y: float, z: float, ex: float, ey: float, ez: float, x_from: float
) -> float:
    """Field potential (J) -q E . (r - r_edge) inside the region x >= x_from, 0 outside
    [docs/model.md §9]; continuous at the edge for E along x. ``x_from = -inf``: -q E . r."""
    if x < x_from:
        return 0.0
    dx = x - x_from if math.isfinite(x_from) else x
    return -q * (ex * dx + ey * y + ez * z)
