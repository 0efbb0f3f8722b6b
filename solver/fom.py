"""Figures of merit [docs/model.md §6], cheap to recompute from final positions.

For a population (the particles that remain, or the deposited ones) with positions
(x, y, z), masses m, d = sqrt(y^2 + z^2) the radial distance from the target axis:

* ``deposition_fraction``: count with d <= d_tar divided by the scene's initial N;
* ``mean_x`` (layer thickness), ``var_x`` = (1/n) sum (x - mean_x)^2 over the n
  members (the paper calls it a standard deviation; its formula is this variance),
  ``std_x`` = sqrt(var_x); the same for d (``mean_d``, ``var_d``, ``std_d``);
* mass-weighted ``skew_x``, ``kurt_x``, ``skew_d``, ``kurt_d`` (kurtosis, not excess);
* ``count`` (n) and ``removed`` (particles that left the window).
"""

from __future__ import annotations

import numpy as np

FOM_KEYS = (
    "count",
    "deposition_fraction",
    "mean_x",
    "var_x",
    "std_x",
    "mean_d",
    "var_d",
    "std_d",
    "skew_x",
    "kurt_x",
    "skew_d",
    "kurt_d",
    "removed",
)


def _moments(values: np.ndarray, weights: np.ndarray) -> tuple[float, float]:
    w = weights / weights.sum()
    mean = float((w * values).sum())
    var = float((w * (values - mean) ** 2).sum())
    if var <= 0.0:
        return 0.0, 0.0
    skew = float((w * (values - mean) ** 3).sum()) / var**1.5
    kurt = float((w * (values - mean) ** 4).sum()) / var**2
    return skew, kurt


def figures_of_merit(
    positions: np.ndarray, masses: np.ndarray, d_tar: float, initial_count: int, removed: int
) -> dict[str, float]:
    """Figures of merit of one population; positions (n, 3) in m, masses (n,) in kg."""
    positions = np.asarray(positions, float).reshape(-1, 3)
    n = positions.shape[0]
    out: dict[str, float] = {"count": n, "removed": int(removed)}
    if n == 0:
        out.update({k: float("nan") for k in FOM_KEYS if k not in out})
        out["deposition_fraction"] = 0.0
        return out
    x = positions[:, 0]
    d = np.hypot(positions[:, 1], positions[:, 2])
    out["deposition_fraction"] = float(np.count_nonzero(d <= d_tar)) / initial_count
    out["mean_x"] = float(x.mean())
    out["var_x"] = float(((x - x.mean()) ** 2).mean())
    out["std_x"] = float(np.sqrt(out["var_x"]))
    out["mean_d"] = float(d.mean())
    out["var_d"] = float(((d - d.mean()) ** 2).mean())
    out["std_d"] = float(np.sqrt(out["var_d"]))
    out["skew_x"], out["kurt_x"] = _moments(x, masses)
    out["skew_d"], out["kurt_d"] = _moments(d, masses)
    return out


def deposited_mask(
    positions: np.ndarray, radii: np.ndarray, wall_x: float, facing: int, skin: float
) -> np.ndarray:
    """Particles touching the wall within the contact skin (skin as a fraction of the radius)."""
    x = np.asarray(positions, float).reshape(-1, 3)[:, 0]
    gap = (wall_x - x - radii) if facing < 0 else (x - radii - wall_x)
    return gap <= skin * radii
