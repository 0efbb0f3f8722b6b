"""Contact detection kernels [docs/model.md §3]: a hashed cell list and contact geometry.

Conventions (``solver/laws/contact.py``): for contact k between particles i = ci[k]
and j = cj[k] (j = -1: the wall), n_k points from i to j (into the wall); the closing
speed c = (v_i - v_j) . n is positive when approaching.

Shapes: R, V, A (accelerations F/m) are (3, N); per-contact arrays are (M,).
"""

from __future__ import annotations

import math

import numpy as np

from ..laws import wall as wall_law
from .jit import jit, law

_wall_gap = law(wall_law.wall_gap)


_HASH_X = 73856093
_HASH_Y = 19349663
_HASH_Z = 83492791


@jit
def _cell_hash(ix, iy, iz, size):
    h = (ix * _HASH_X) ^ (iy * _HASH_Y) ^ (iz * _HASH_Z)
    return h % size if h >= 0 else (-h) % size


@jit
def find_pair_candidates(R, V, A, radius, dt, skin, cell, out_i, out_j):
    """Pairs whose gap may close within the step: gap <= max(c, c + A dt, 0) dt + skin.

    A hashed cell list with cells of edge ``cell`` (at least the largest possible
    reach 2 a_max + margin) finds neighbours in O(N); each pair is tested once
    (j > i). Writes up to ``out_i.size`` pairs into out_i/out_j and returns the
    number found (may exceed the capacity: then the caller grows the buffers and
    calls again). ``skin`` is per particle pair: skin * min(a_i, a_j).
    """
    n = radius.size
    size = 2 * n + 1
    cx = np.empty(n, np.int64)
    cy = np.empty(n, np.int64)
    cz = np.empty(n, np.int64)
    bucket = np.empty(n, np.int64)
    inv = 1.0 / cell
    for i in range(n):
        cx[i] = int(math.floor(R[0, i] * inv))
        cy[i] = int(math.floor(R[1, i] * inv))
        cz[i] = int(math.floor(R[2, i] * inv))
        bucket[i] = _cell_hash(cx[i], cy[i], cz[i], size)
    start = np.zeros(size + 1, np.int64)
    for i in range(n):
        start[bucket[i] + 1] += 1
    for b in range(size):
        start[b + 1] += start[b]
    fill = start[:-1].copy()
    order = np.empty(n, np.int64)
    for i in range(n):
        order[fill[bucket[i]]] = i
        fill[bucket[i]] += 1
    found = 0
    for i in range(n):
        for ox in range(-1, 2):
            for oy in range(-1, 2):
                for oz in range(-1, 2):
                    kx = cx[i] + ox
                    ky = cy[i] + oy
                    kz = cz[i] + oz
                    b = _cell_hash(kx, ky, kz, size)
                    for s in range(start[b], start[b + 1]):
                        j = order[s]
                        if j <= i or cx[j] != kx or cy[j] != ky or cz[j] != kz:
                            continue
                        dx = R[0, j] - R[0, i]
                        dy = R[1, j] - R[1, i]
                        dz = R[2, j] - R[2, i]
                        d = math.sqrt(dx * dx + dy * dy + dz * dz)
                        gap = d - radius[i] - radius[j]
                        nx = dx / d
                        ny = dy / d
                        nz = dz / d
                        c = (V[0, i] - V[0, j]) * nx + (V[1, i] - V[1, j]) * ny + (V[2, i] - V[2, j]) * nz
                        push = (A[0, i] - A[0, j]) * nx + (A[1, i] - A[1, j]) * ny + (A[2, i] - A[2, j]) * nz
                        # margin: what the smooth push could move the pair if the contacts that
                        # hold it gave way this step (saves re-detection rounds)
                        margin = 0.0
                        if skin > 0.0:
                            margin = (
                                (
                                    math.sqrt(A[0, i] ** 2 + A[1, i] ** 2 + A[2, i] ** 2)
                                    + math.sqrt(A[0, j] ** 2 + A[1, j] ** 2 + A[2, j] ** 2)
                                )
                                * dt
                                * dt
                            )
                        reach = max(c, c + push * dt, 0.0) * dt + skin * min(radius[i], radius[j]) + margin
                        if gap <= reach:
                            if found < out_i.size:
                                out_i[found] = i
                                out_j[found] = j
                            found += 1
    return found


@jit
def find_wall_candidates(R, V, A, radius, wall_x, facing, dt, skin, out_i):
    """Particles that touch the wall or may reach it within the step (same test)."""
    found = 0
    nx = -facing
    for i in range(radius.size):
        gap = _wall_gap(R[0, i], radius[i], wall_x, facing)
        c = V[0, i] * nx
        push = A[0, i] * nx
        if gap <= max(c, c + push * dt, 0.0) * dt + skin * radius[i]:
            out_i[found] = i
            found += 1
    return found


@jit
def contact_geometry(ci, cj, R, V, A, radius, inv_mass, wall_x, facing, nrm, gap, closing, push, mu_red):
    """Normal, gap, closing speed, relative smooth push and reduced mass of each contact."""
    for k in range(ci.size):
        i = ci[k]
        j = cj[k]
        if j >= 0:
            dx = R[0, j] - R[0, i]
            dy = R[1, j] - R[1, i]
            dz = R[2, j] - R[2, i]
            d = math.sqrt(dx * dx + dy * dy + dz * dz)
            nx = dx / d
            ny = dy / d
            nz = dz / d
            gap[k] = d - radius[i] - radius[j]
            closing[k] = (V[0, i] - V[0, j]) * nx + (V[1, i] - V[1, j]) * ny + (V[2, i] - V[2, j]) * nz
            push[k] = (A[0, i] - A[0, j]) * nx + (A[1, i] - A[1, j]) * ny + (A[2, i] - A[2, j]) * nz
            mu_red[k] = 1.0 / (inv_mass[i] + inv_mass[j])
        else:
            nx = -facing
            ny = 0.0
            nz = 0.0
            gap[k] = _wall_gap(R[0, i], radius[i], wall_x, facing)
            closing[k] = V[0, i] * nx
            push[k] = A[0, i] * nx
            mu_red[k] = 1.0 / inv_mass[i]
        nrm[0, k] = nx
        nrm[1, k] = ny
        nrm[2, k] = nz


@jit
def overlap_stats(ci, cj, R, radius):
    """(largest, mean) overlap of touching pairs as a fraction of the smaller radius; count."""
    largest = 0.0
    total = 0.0
    count = 0
    for k in range(ci.size):
        i = ci[k]
        j = cj[k]
        if j < 0:
            continue
        d = math.sqrt((R[0, j] - R[0, i]) ** 2 + (R[1, j] - R[1, i]) ** 2 + (R[2, j] - R[2, i]) ** 2)
        over = (radius[i] + radius[j] - d) / min(radius[i], radius[j])
        if over > 0.0:
            largest = max(largest, over)
            total += over
            count += 1
    return largest, total / max(count, 1), count
