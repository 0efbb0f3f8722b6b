"""The wall [docs/model.md §2, 3]: the gap a contact sees and the penalty's backstop.

The wall is the plane x = wall_x with the domain on the side ``facing`` (-1: x < wall_x).
:func:`wall_gap` is the contact's signed distance from the sphere's surface to the plane
(positive apart); :func:`penetration` the penalty's depth (positive inside). They are the
same distance with opposite signs, written as the two kernels have always evaluated them.
"""

from __future__ import annotations


def wall_gap(x: float, radius: float, wall_x: float, facing: float) -> float:
    """Gap (m) between a sphere at x and the wall plane; negative when it penetrates."""
    return (wall_x - x - radius) if facing < 0.0 else (x - radius - wall_x)


def penetration(x: float, radius: float, wall_x: float, facing: float) -> float:
    """Depth (m) by which a sphere at x with the given radius passes the wall plane.

    ``facing = -1``: the domain is x < wall_x. Negative: the gap to the wall.
    """
    return (x + radius - wall_x) if facing < 0.0 else (wall_x - (x - radius))


def penalty_force(depth: float, stiffness: float, exponent: float) -> float:
    """Magnitude K delta^beta (N) for depth delta > 0, else 0; it acts along the facing."""
    if depth <= 0.0:
        return 0.0
    return stiffness * depth**exponent


def penalty_energy(depth: float, stiffness: float, exponent: float) -> float:
    """Stored energy K delta^(beta+1)/(beta+1) (J) of a penetration delta > 0."""
    if depth <= 0.0:
        return 0.0
    return stiffness * depth ** (exponent + 1.0) / (exponent + 1.0)
