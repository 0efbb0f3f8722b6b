"""Particle state and its initial generation [docs/model.md §1, 7].

Shapes: R, V are (3, N) float64 (rows x, y, z), radius, mass, inv_mass and
charge (N,), ids (N,) int64 the particle's index in the scene as generated
(stable across removals, which compact the arrays).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .kernels.jit import jit
from .scene import Scene, SceneError


@dataclass
class State:
    R: np.ndarray
    V: np.ndarray
    radius: np.ndarray
    mass: np.ndarray
    inv_mass: np.ndarray
    charge: np.ndarray
    ids: np.ndarray
    spring_i: np.ndarray
    spring_j: np.ndarray
    spring_rest: np.ndarray
    t: float = 0.0

    @property
    def count(self) -> int:
        return int(self.radius.size)

    def keep(self, keep: np.ndarray) -> None:
        """Drop the particles where ``keep`` is False (and springs that touch them)."""
        new_index = np.cumsum(keep) - 1
        if self.spring_i.size:
            alive = keep[self.spring_i] & keep[self.spring_j]
            self.spring_i = new_index[self.spring_i[alive]].astype(np.int64)
            self.spring_j = new_index[self.spring_j[alive]].astype(np.int64)
            self.spring_rest = self.spring_rest[alive]
        self.R = np.ascontiguousarray(self.R[:, keep])
        self.V = np.ascontiguousarray(self.V[:, keep])
        for name in ("radius", "mass", "inv_mass", "charge", "ids"):
            setattr(self, name, np.ascontiguousarray(getattr(self, name)[keep]))


#: relative widening of a grid cell beyond the contact distance 2 a_max: a pair closer
#: than 2 a_max (as the floating-point test sees it) then always lies in the same or in
#: adjacent cells, whatever the rounding of the cell index (error ~ cells per axis x 1e-16)
_CELL_MARGIN = 1e-6
#: the RSA grid is dense (one list head per cell): at most this many cells per sphere to
#: place (plus a floor), so a dilute droplet coarsens its grid instead of its memory growing
#: with the droplet's volume; the natural grid of the cluster presets (packing fraction
#: 0.125) needs 8 cells per sphere
_RSA_CELLS_PER_SPHERE = 16
_RSA_CELLS_FLOOR = 4096
#: the sorted grid of _first_overlap numbers its cells with one int64: at most 2^20 per axis
_MAX_CELLS_PER_AXIS = 2**20


@jit
def _rsa_place(candidates, radius, placed, count, lo, inv_cell, side, head, nxt, stats):
    """Add candidates that overlap no placed sphere; returns the new count.

    candidates (K, 3) and placed (M, 3) in m (placed[:count] are the spheres so far);
    radius in m. The placed spheres are also kept in a dense uniform grid of ``side``^3
    cells of edge 1 / ``inv_cell`` >= 2 radius starting at ``lo`` (m, every axis): ``head``
    (side^3,) int64 the newest sphere of each cell (-1: none), ``nxt`` (M,) int64 the one
    placed before it in the same cell. A candidate is tested only against the 27 cells
    around its own, which hold every sphere it can overlap, so its decision is the one
    of the test against all placed spheres (the same d2 < (2 radius)^2 on the same
    numbers) at O(1) cost instead of O(count). ``stats`` (2,) int64 accumulates the
    distance tests made and the candidates examined.
    """
    limit = (2.0 * radius) ** 2
    top = side - 1
    for k in range(candidates.shape[0]):
        if count == placed.shape[0]:
            break
        x = candidates[k, 0]
        y = candidates[k, 1]
        z = candidates[k, 2]
        # clamped cell indices: clamping is 1-Lipschitz, so neighbours stay neighbours
        ix = min(max(int(math.floor((x - lo) * inv_cell)), 0), top)
        iy = min(max(int(math.floor((y - lo) * inv_cell)), 0), top)
        iz = min(max(int(math.floor((z - lo) * inv_cell)), 0), top)
        stats[1] += 1
        ok = True
        for ax in range(max(ix - 1, 0), min(ix + 1, top) + 1):
            for ay in range(max(iy - 1, 0), min(iy + 1, top) + 1):
                for az in range(max(iz - 1, 0), min(iz + 1, top) + 1):
                    m = head[(ax * side + ay) * side + az]
                    while m >= 0:
                        stats[0] += 1
                        d2 = (placed[m, 0] - x) ** 2 + (placed[m, 1] - y) ** 2 + (placed[m, 2] - z) ** 2
                        if d2 < limit:
                            ok = False
                            break
                        m = nxt[m]
                    if not ok:
                        break
                if not ok:
                    break
            if not ok:
                break
        if ok:
            placed[count, 0] = x
            placed[count, 1] = y
            placed[count, 2] = z
            cell = (ix * side + iy) * side + iz
            nxt[count] = head[cell]
            head[cell] = count
            count += 1
    return count


def _rsa_grid(count: int, radius: float, reach: float) -> tuple[float, float, int]:
    """(lower corner in m, 1 / cell edge in 1/m, cells per axis) of the RSA grid that
    covers the cube [-reach, reach]^3 of the candidates with cells of edge >= 2 radius
    (wider where the cell budget of a dilute droplet asks for it)."""
    extent = max(2.0 * reach, 0.0)
    per_axis_cap = max(int(round((_RSA_CELLS_PER_SPHERE * count + _RSA_CELLS_FLOOR) ** (1.0 / 3.0))), 1)
    cell = max(2.0 * radius * (1.0 + _CELL_MARGIN), extent / per_axis_cap)
    if not cell > 0.0:  # radius 0 and a point droplet: one cell holds everything
        return -reach, 0.0, 1
    side = min(max(int(math.ceil(extent / cell)), 1), per_axis_cap)
    return -reach, 1.0 / cell, side


def random_sequential_addition(
    count: int,
    radius: float,
    sphere_radius: float,
    center,
    seed: int,
    max_attempts: int,
    stats: np.ndarray | None = None,
) -> np.ndarray:
    """``count`` non-overlapping sphere centres (count, 3) in m inside a sphere (fully inside).

    Uniform candidates in the ball of radius sphere_radius - radius, accepted when they
    overlap no sphere placed before (random sequential addition), seeded. A uniform grid
    prunes the overlap test to the neighbouring cells (O(1) per candidate, O(count)
    overall); the candidates and the decisions are those of the test against every
    placed sphere, so the positions are bit-identical to it. ``stats`` (2,) int64, if
    given, accumulates (distance tests, candidates examined).
    """
    rng = np.random.default_rng(seed)
    placed = np.empty((count, 3))
    done = 0
    tried = 0
    reach = sphere_radius - radius
    lo, inv_cell, side = _rsa_grid(count, radius, reach)
    head = np.full(side**3, -1, np.int64)
    nxt = np.full(count, -1, np.int64)
    counters = np.zeros(2, np.int64) if stats is None else stats
    while done < count and tried < max_attempts:
        batch = min(max(4 * (count - done), 256), max_attempts - tried)
        direction = rng.normal(size=(batch, 3))
        direction /= np.linalg.norm(direction, axis=1)[:, None]
        points = direction * (reach * rng.random(batch) ** (1.0 / 3.0))[:, None]
        done = _rsa_place(points, radius, placed, done, lo, inv_cell, side, head, nxt, counters)
        tried += batch
    if done < count:
        raise SceneError(
            f"scene key 'particles.count' = {count}: random sequential addition placed only "
            f"{done} spheres of radius {radius:g} in a sphere of radius {sphere_radius:g} after "
            f"{tried} attempts; allowed: fewer or smaller particles, a larger sphere_radius "
            f"or more particles.max_attempts"
        )
    return placed + np.asarray(center)[None, :]


@jit
def _overlapping(P, radius, i, j):
    """(overlap?, centre distance in m) of spheres i and j, the test of explicit lists."""
    d = math.sqrt((P[i, 0] - P[j, 0]) ** 2 + (P[i, 1] - P[j, 1]) ** 2 + (P[i, 2] - P[j, 2]) ** 2)
    return d < radius[i] + radius[j] - 1e-12 * (radius[i] + radius[j]), d


@jit
def _first_overlap_all_pairs(P, radius):
    """The first overlapping pair (lowest i, then lowest j > i) by testing all pairs:
    O(N^2), for positions a grid cannot number (non-finite coordinates)."""
    n = P.shape[0]
    for i in range(n):
        for j in range(i + 1, n):
            hit, d = _overlapping(P, radius, i, j)
            if hit:
                return i, j, d
    return -1, -1, 0.0


@jit
def _first_overlap(P, radius):
    """The first overlapping pair (i, j, distance in m) of positions P (N, 3) in m with
    radii (N,) in m, or (-1, -1, 0.0): the lowest i that overlaps a later sphere and its
    lowest such j, as testing all pairs in order finds it.

    A sorted uniform grid (cells of edge >= 2 max(radius), numbered with one int64 and
    sorted; a cell's members found by binary search) gives every sphere the spheres of
    its 27 neighbouring cells, which include all it can overlap: O(N log N). Polydisperse
    radii are covered by sizing the cells by the largest radius.
    """
    n = P.shape[0]
    if n < 2:
        return -1, -1, 0.0
    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    finite = True
    for i in range(n):
        finite = finite and math.isfinite(radius[i])
        for a in range(3):
            v = P[i, a]
            finite = finite and math.isfinite(v)
            lo[a] = min(lo[a], v)
            hi[a] = max(hi[a], v)
    if not finite:
        return _first_overlap_all_pairs(P, radius)
    r_max = radius.max()
    extent = max(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2])
    if r_max <= 0.0:
        return -1, -1, 0.0  # d < (a_i + a_j)(1 - 1e-12) <= 0 never holds
    cell = max(2.0 * r_max * (1.0 + _CELL_MARGIN), extent / (_MAX_CELLS_PER_AXIS - 1))
    inv = 1.0 / cell
    sides = np.empty(3, np.int64)
    for a in range(3):
        sides[a] = min(int(math.floor((hi[a] - lo[a]) * inv)) + 1, _MAX_CELLS_PER_AXIS)
    cx = np.empty(n, np.int64)
    cy = np.empty(n, np.int64)
    cz = np.empty(n, np.int64)
    key = np.empty(n, np.int64)
    for i in range(n):
        cx[i] = min(int(math.floor((P[i, 0] - lo[0]) * inv)), sides[0] - 1)
        cy[i] = min(int(math.floor((P[i, 1] - lo[1]) * inv)), sides[1] - 1)
        cz[i] = min(int(math.floor((P[i, 2] - lo[2]) * inv)), sides[2] - 1)
        key[i] = (cx[i] * sides[1] + cy[i]) * sides[2] + cz[i]
    order = np.argsort(key)
    sorted_key = key[order]
    for i in range(n):
        best = -1
        best_d = 0.0
        for ax in range(max(cx[i] - 1, 0), min(cx[i] + 1, sides[0] - 1) + 1):
            for ay in range(max(cy[i] - 1, 0), min(cy[i] + 1, sides[1] - 1) + 1):
                for az in range(max(cz[i] - 1, 0), min(cz[i] + 1, sides[2] - 1) + 1):
                    k = (ax * sides[1] + ay) * sides[2] + az
                    s = np.searchsorted(sorted_key, k)
                    while s < n and sorted_key[s] == k:
                        j = order[s]
                        s += 1
                        if j <= i or (best >= 0 and j > best):
                            continue
                        hit, d = _overlapping(P, radius, i, j)
                        if hit:
                            best = j
                            best_d = d
        if best >= 0:
            return i, best, best_d
    return -1, -1, 0.0


def initial_state(scene: Scene) -> State:
    """Generate the particles of a scene; overlapping explicit lists are refused."""
    p = scene.particles
    if p.generator == "rsa-sphere":
        n = p.count
        positions = random_sequential_addition(
            n, p.radius, p.sphere_radius, p.center, scene.seed, p.max_attempts
        )
        radius = np.full(n, p.radius)
        charge = np.full(n, p.charge)
        velocities = np.tile(np.asarray(p.velocity, float), (n, 1))
    else:
        positions = np.asarray(p.positions, float)
        n = positions.shape[0]
        radius = np.asarray(p.radii, float) if p.radii else np.full(n, p.radius)
        charge = np.asarray(p.charges, float) if p.charges else np.full(n, p.charge)
        velocities = (
            np.asarray(p.velocities, float)
            if p.velocities
            else np.tile(np.asarray(p.velocity, float), (n, 1))
        )
        i, j, d = _first_overlap(positions, radius)
        if i >= 0:
            raise SceneError(
                f"scene key 'particles.positions' = particles {i} and {j}: they overlap "
                f"(distance {d:g} < {radius[i] + radius[j]:g}); allowed: non-overlapping spheres"
            )
    mass = p.density * 4.0 / 3.0 * math.pi * radius**3
    R = np.ascontiguousarray(positions.T)
    if scene.spring is not None:
        pairs = np.asarray(scene.spring.pairs, np.int64).reshape(-1, 2)
        si, sj = pairs[:, 0].copy(), pairs[:, 1].copy()
        if scene.spring.rest_length is None:
            rest = np.linalg.norm(R[:, sj] - R[:, si], axis=0)
        else:
            rest = np.full(si.size, scene.spring.rest_length)
    else:
        si = sj = np.zeros(0, np.int64)
        rest = np.zeros(0)
    return State(
        R=R,
        V=np.ascontiguousarray(velocities.T),
        radius=radius,
        mass=mass,
        inv_mass=1.0 / mass,
        charge=charge,
        ids=np.arange(n, dtype=np.int64),
        spring_i=si,
        spring_j=sj,
        spring_rest=rest,
    )
