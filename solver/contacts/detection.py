"""Contact candidates [docs/model.md §3]: which pairs and wall contacts a step must consider.

Predictive: a pair is a candidate when its gap may close within the step,
gap <= max(c, c + A dt, 0) dt + skin (c the closing speed, A the relative smooth push),
found with the hashed cell list of ``kernels.detection``; the wall likewise. The
cell edge covers the largest reach, 2 a_max + 2 (v_max + A_max dt) dt + skin a_max + 2 A_max dt^2
(the kernel's margin; ``tests/test_contact_detection.py`` checks the set against brute force).
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..kernels import detection as kd
from ..state import State


class CandidateFinder:
    """Candidate search with buffers kept between calls; ``seconds`` accumulates its time."""

    def __init__(self, pairs: bool, wall) -> None:
        self.pairs_on = pairs
        self.wall = wall
        self._pi = np.zeros(64, np.int64)
        self._pj = np.zeros(64, np.int64)
        self.seconds = 0.0

    def _pair_search(self, R, V, A, radius, dt, skin, cell) -> int:
        while True:
            found = kd.find_pair_candidates(R, V, A, radius, dt, skin, cell, self._pi, self._pj)
            if found <= self._pi.size:
                return found
            self._pi = np.zeros(2 * found, np.int64)
            self._pj = np.zeros(2 * found, np.int64)

    def candidates(
        self, state: State, V: np.ndarray, A: np.ndarray, dt: float, skin: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Pairs (j >= 0) and wall contacts (j = -1) whose gap may close within dt at
        velocities V (3, N) and accelerations A (3, N). ``skin`` (fraction of the radius)
        is added to the reach; a negative value asks for pairs that would overlap by more."""
        t0 = time.perf_counter()
        parts_i, parts_j = [], []
        if self.pairs_on and state.count > 1:
            speed = float(np.sqrt((V**2).sum(axis=0)).max())
            accel = float(np.sqrt((A**2).sum(axis=0)).max())
            a_max = float(state.radius.max())
            # the kernel's reach: closing 2 (v_max + a_max dt) dt, the skin, and with a skin its
            # margin (|A_i| + |A_j|) dt^2 <= 2 a_max dt^2; a cell at least that wide sees every pair
            margin = 2.0 * accel * dt * dt if skin > 0.0 else 0.0
            cell = 2.0 * a_max + 2.0 * (speed + accel * dt) * dt + max(skin, 0.0) * a_max + margin
            if not math.isfinite(cell):
                cell = 2.0 * a_max
            found = self._pair_search(state.R, V, A, state.radius, dt, skin, cell)
            parts_i.append(self._pi[:found].copy())
            parts_j.append(self._pj[:found].copy())
        if self.wall is not None:
            w = self.wall
            out = np.empty(state.count, np.int64)
            found = kd.find_wall_candidates(state.R, V, A, state.radius, w.x, float(w.facing), dt, skin, out)
            parts_i.append(out[:found])
            parts_j.append(np.full(found, -1, np.int64))
        self.seconds += time.perf_counter() - t0
        if not parts_i:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        return np.concatenate(parts_i), np.concatenate(parts_j)

    def overlaps(self, state: State) -> tuple[float, float, int]:
        """Largest and mean pair overlap (fraction of the smaller radius) and the count."""
        if not self.pairs_on or state.count < 2:
            return 0.0, 0.0, 0
        zeros = np.zeros_like(state.V)
        found = self._pair_search(
            state.R, zeros, zeros, state.radius, 0.0, 0.0, 2.0 * float(state.radius.max()) * 1.01
        )
        largest, mean, count = kd.overlap_stats(self._pi[:found], self._pj[:found], state.R, state.radius)
        return float(largest), float(mean), int(count)


def order_from_wall(state: State, wall, ci: np.ndarray, cj: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Contacts sorted from the wall outwards (wall contacts first, then pairs by the
    distance of their midpoint from the wall), so a Gauss-Seidel pass carries support
    up a pile."""
    x = state.R[0]
    mid = np.where(cj >= 0, 0.5 * (x[ci] + x[np.maximum(cj, 0)]), x[ci])
    if wall is not None:
        dist = np.abs(wall.x - mid) + np.where(cj >= 0, 0.0, -1e300)
    else:
        dist = mid
    order = np.argsort(dist, kind="stable")
    return ci[order], cj[order]


def geometry(state: State, A: np.ndarray, ci: np.ndarray, cj: np.ndarray, wall):
    """(normals (3, M), gaps, closing speeds, relative pushes, reduced masses) of contacts."""
    m = ci.size
    nrm = np.empty((3, m))
    gap = np.empty(m)
    closing = np.empty(m)
    push = np.empty(m)
    mu_red = np.empty(m)
    kd.contact_geometry(
        ci,
        cj,
        state.R,
        state.V,
        A,
        state.radius,
        state.inv_mass,
        wall.x if wall is not None else 0.0,
        float(wall.facing) if wall is not None else -1.0,
        nrm,
        gap,
        closing,
        push,
        mu_red,
    )
    return nrm, gap, closing, push, mu_red
