"""Wall penalty [MODEL.md 2]: K delta^beta pushing a penetrating particle back out."""

from __future__ import annotations

from ..jit import jit


@jit
def penetration(x: float, radius: float, wall_x: float, facing: float) -> float:
    """Depth (m) by which a sphere at x with the given radius passes the wall plane.

    ``facing = -1``: the domain is x < wall_x. Negative: the gap to the wall.
    """
    return (x + radius - wall_x) if facing < 0.0 else (wall_x - (x - radius))


@jit
def penalty_force(depth: float, stiffness: float, exponent: float) -> float:
    """Magnitude K delta^beta (N) for depth delta > 0, else 0; it acts along the facing."""
    if depth <= 0.0:
        return 0.0
    return stiffness * depth ** exponent


@jit
def penalty_energy(depth: float, stiffness: float, exponent: float) -> float:
    """Stored energy K delta^(beta+1)/(beta+1) (J) of a penetration delta > 0."""
    if depth <= 0.0:
        return 0.0
    return stiffness * depth ** (exponent + 1.0) / (exponent + 1.0)
