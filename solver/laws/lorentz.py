"""Environment force [MODEL.md 2]: F = q (E + v x B)."""

from __future__ import annotations

from ..jit import jit


@jit
def lorentz_force(q, ex, ey, ez, vx, vy, vz, bx, by, bz):
    """Lorentz force (N) on charge q (C) at velocity v (m/s) in E (N/C) and B (T).

    Returns the tuple (Fx, Fy, Fz). The magnetic part does no work (F . v = 0).
    """
    return (
        q * (ex + vy * bz - vz * by),
        q * (ey + vz * bx - vx * bz),
        q * (ez + vx * by - vy * bx),
    )


@jit
def in_field_region(x: float, x_from: float) -> float:
    """1.0 where the E region (x >= x_from) holds the point, else 0.0 [MODEL.md 7]."""
    return 1.0 if x >= x_from else 0.0
