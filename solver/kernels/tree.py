"""Barnes-Hut octree for the near-field pair law [docs/model.md §2.6].

One evaluation (positions as three float64 arrays of shape (N,)):

1. **Order.** Morton codes (21 bits per axis in the bounding cube) and a sort; the
   particles are copied into that order, so every tree node is a contiguous range.
2. **Build.** A compressed octree in depth-first preorder: a range splits at the first
   level where its codes differ (no single-child chains), down to ``leaf_size``
   particles; ``skip[k]`` is the index after node k's subtree (a stackless walk).
3. **Moments.** Per node: count n, centroid c, second moments Q about c and the radius
   b_max = max |r_j - c| (exact, from the particles).
4. **Walk, per leaf (group walk).** For the leaf's particles as a group (centroid g,
   radius r_B) a node is *accepted* when, for every particle of the group,
   D > b_max / theta and the nearest pair is farther than ``direct_within``:
   ``|c - g| - r_B > b_max / theta`` and ``|c - g| - r_B - b_max > direct_within``.
   Accepted nodes act through their multipole (``laws.near_field.node_force``, to
   quadrupole order); leaves that are not accepted are summed pair by pair; others are
   opened. The lists are copied into contiguous arrays so the per-particle loops over
   them vectorise.

The group test is conservative (it implies the per-particle test), and with
theta < 1 a node never accepts a group inside it. The forces are not exactly
antisymmetric (i sees j's node, j sees i's leaf), so momentum is conserved only to the
truncation error (tests/test_tree.py measures it). Cost O(N log N) at fixed theta.
Each kernel ADDS into the force arrays (or returns the potential); none zeroes them.
"""

from __future__ import annotations

import math

import numpy as np

from ..laws import near_field as laws
from .jit import jit, law

_node_force = law(laws.node_force)
_node_force_b12 = law(laws.node_force_b12)
_node_potential = law(laws.node_potential)
_node_potential_b12 = law(laws.node_potential_b12)
_pair_potential_b12_r2 = law(laws.pair_potential_b12_r2)
_pair_coefficient_b12 = law(laws.pair_coefficient_b12)
_pair_coefficient = law(laws.pair_coefficient)
_term_potential_r2 = law(laws.term_potential_r2)

LEVELS = 21  # bits per axis of a Morton code (3 x 21 = 63 bits)


@jit
def _spread(v):
    """The 21 low bits of v spread to every third bit (Morton interleave)."""
    v = v & 0x1FFFFF
    v = (v | (v << 32)) & 0x1F00000000FFFF
    v = (v | (v << 16)) & 0x1F0000FF0000FF
    v = (v | (v << 8)) & 0x100F00F00F00F00F
    v = (v | (v << 4)) & 0x10C30C30C30C30C3
    v = (v | (v << 2)) & 0x1249249249249249
    return v


@jit
def morton_order(x, y, z):
    """(order, codes): the permutation that sorts the particles by Morton code, and the
    sorted codes (int64, shape (N,)). Coordinates are scaled to the bounding cube."""
    n = x.shape[0]
    lo_x, lo_y, lo_z = x.min(), y.min(), z.min()
    side = max(x.max() - lo_x, y.max() - lo_y, z.max() - lo_z)
    scale = (2.0**LEVELS - 1.0) / side if side > 0.0 else 0.0
    codes = np.empty(n, np.int64)
    for i in range(n):
        ix = np.int64((x[i] - lo_x) * scale)
        iy = np.int64((y[i] - lo_y) * scale)
        iz = np.int64((z[i] - lo_z) * scale)
        codes[i] = (_spread(ix) << 2) | (_spread(iy) << 1) | _spread(iz)
    order = np.argsort(codes, kind="mergesort")
    return order, codes[order]


@jit
def build(codes, leaf_size):
    """The compressed octree of Morton-sorted ``codes`` in preorder.

    Returns (count, start, end, skip): node k holds the sorted particles
    start[k] <= p < end[k]; skip[k] is the node after its subtree (k + 1 for a leaf).
    At most 2N nodes (every inner node has two or more children).
    """
    n = codes.shape[0]
    cap = max(2 * n, 1)
    start = np.empty(cap, np.int64)
    end = np.empty(cap, np.int64)
    parent = np.empty(cap, np.int64)
    depth = 8 * (LEVELS + 2)
    st_s = np.empty(depth, np.int64)
    st_e = np.empty(depth, np.int64)
    st_l = np.empty(depth, np.int64)
    st_p = np.empty(depth, np.int64)
    bounds = np.empty(9, np.int64)
    st_s[0] = 0
    st_e[0] = n
    st_l[0] = 0
    st_p[0] = -1
    top = 1
    count = 0
    while top > 0:
        top -= 1
        s = st_s[top]
        e = st_e[top]
        level = st_l[top]
        k = count
        count += 1
        start[k] = s
        end[k] = e
        parent[k] = st_p[top]
        if e - s <= leaf_size:
            continue
        # the first level at which the range's codes differ (compression)
        while level < LEVELS:
            shift = 3 * (LEVELS - 1 - level)
            if (codes[s] >> shift) & 7 != (codes[e - 1] >> shift) & 7:
                break
            level += 1
        if level >= LEVELS:
            continue  # coincident codes: a leaf whatever its size
        shift = 3 * (LEVELS - 1 - level)
        nb = 0
        bounds[0] = s
        for p in range(s + 1, e):
            if (codes[p] >> shift) & 7 != (codes[p - 1] >> shift) & 7:
                nb += 1
                bounds[nb] = p
        nb += 1
        bounds[nb] = e
        for c in range(nb - 1, -1, -1):  # reversed: the first child is popped next
            st_s[top] = bounds[c]
            st_e[top] = bounds[c + 1]
            st_l[top] = level + 1
            st_p[top] = k
            top += 1
    size = np.ones(count, np.int64)
    for k in range(count - 1, 0, -1):
        size[parent[k]] += size[k]
    skip = np.empty(count, np.int64)
    for k in range(count):
        skip[k] = k + size[k]
    return count, start[:count], end[:count], skip


@jit
def moments(x, y, z, start, end):
    """Per node (shape (count,) each): count n, centroid, second moments about it
    (xx, xy, xz, yy, yz, zz) and the radius b_max, from the sorted positions."""
    m = start.shape[0]
    n = np.empty(m)
    cx = np.empty(m)
    cy = np.empty(m)
    cz = np.empty(m)
    q = np.zeros((6, m))
    bmax = np.empty(m)
    for k in range(m):
        s = start[k]
        e = end[k]
        sx = 0.0
        sy = 0.0
        sz = 0.0
        for p in range(s, e):
            sx += x[p]
            sy += y[p]
            sz += z[p]
        count = e - s
        gx = sx / count
        gy = sy / count
        gz = sz / count
        qxx = qxy = qxz = qyy = qyz = qzz = 0.0
        b2 = 0.0
        for p in range(s, e):
            dx = x[p] - gx
            dy = y[p] - gy
            dz = z[p] - gz
            qxx += dx * dx
            qxy += dx * dy
            qxz += dx * dz
            qyy += dy * dy
            qyz += dy * dz
            qzz += dz * dz
            b2 = max(b2, dx * dx + dy * dy + dz * dz)
        n[k] = count
        cx[k] = gx
        cy[k] = gy
        cz[k] = gz
        q[0, k] = qxx
        q[1, k] = qxy
        q[2, k] = qxz
        q[3, k] = qyy
        q[4, k] = qyz
        q[5, k] = qzz
        bmax[k] = math.sqrt(b2)
    return n, cx, cy, cz, q, bmax


@jit
def _lists(leaf, x, y, z, start, end, skip, n, cx, cy, cz, q, bmax, inv_theta, direct_within, mlist, dlist):
    """The interaction lists of one leaf: accepted nodes into ``mlist`` (indices) and the
    ranges of the leaves summed pair by pair into ``dlist`` (2, ...) (the leaf itself
    excluded); returns (nodes, ranges)."""
    gx = cx[leaf]
    gy = cy[leaf]
    gz = cz[leaf]
    rb = bmax[leaf]
    count = skip.shape[0]
    nm = 0
    nd = 0
    node = 0
    while node < count:
        if node == leaf:
            node += 1
            continue
        dx = cx[node] - gx
        dy = cy[node] - gy
        dz = cz[node] - gz
        gap = math.sqrt(dx * dx + dy * dy + dz * dz) - rb
        if gap > bmax[node] * inv_theta and gap - bmax[node] > direct_within:
            mlist[nm] = node
            nm += 1
            node = skip[node]
        elif skip[node] == node + 1:
            dlist[0, nd] = start[node]
            dlist[1, nd] = end[node]
            nd += 1
            node += 1
        else:
            node += 1
    return nm, nd


@jit
def _gather(nm, nd, mlist, dlist, x, y, z, n, cx, cy, cz, q, M, P):
    """Copy the accepted nodes' moments into M (10, nm) and the direct particles into
    P (3, ...), contiguous for the vectorised loops; returns the particle count."""
    for t in range(nm):
        k = mlist[t]
        M[0, t] = n[k]
        M[1, t] = cx[k]
        M[2, t] = cy[k]
        M[3, t] = cz[k]
        for c in range(6):
            M[4 + c, t] = q[c, k]
    np_ = 0
    for r in range(nd):
        for p in range(dlist[0, r], dlist[1, r]):
            P[0, np_] = x[p]
            P[1, np_] = y[p]
            P[2, np_] = z[p]
            np_ += 1
    return np_


@jit
def _workspace(count, n):
    """Buffers of the interaction lists: node indices, leaf ranges (2, count), the nodes'
    moments (10, count) and the direct particles' positions (3, n)."""
    return np.empty(count, np.int64), np.empty((2, count), np.int64), np.empty((10, count)), np.empty((3, n))


@jit
def _interactions(
    leaf, xs, ys, zs, start, end, skip, n, cx, cy, cz, q, bmax, inv_theta, direct_within, mlist, dlist, M, P
):
    """The lists of one leaf, gathered contiguous: (accepted nodes in M, direct particles in P)."""
    nm, nd = _lists(
        leaf, xs, ys, zs, start, end, skip, n, cx, cy, cz, q, bmax, inv_theta, direct_within, mlist, dlist
    )
    return nm, _gather(nm, nd, mlist, dlist, xs, ys, zs, n, cx, cy, cz, q, M, P)


@jit
def _setup(x, y, z, leaf_size):
    order, codes = morton_order(x, y, z)
    xs = x[order]
    ys = y[order]
    zs = z[order]
    count, start, end, skip = build(codes, leaf_size)
    n, cx, cy, cz, q, bmax = moments(xs, ys, zs, start, end)
    return order, xs, ys, zs, count, start, end, skip, n, cx, cy, cz, q, bmax


@jit
def _leaf_forces_b12(s, e, xs, ys, zs, nm, M, npart, P, alpha1, alpha2, order, fx, fy, fz):
    """Forces on the sorted particles s <= i < e of one leaf (beta = 1, 2), into fx, fy, fz
    at their original indices ``order[i]``."""
    for i in range(s, e):
        xi = xs[i]
        yi = ys[i]
        zi = zs[i]
        gx = 0.0
        gy = 0.0
        gz = 0.0
        for t in range(nm):
            ax, ay, az = _node_force_b12(
                xi - M[1, t], yi - M[2, t], zi - M[3, t], M[0, t],
                M[4, t], M[5, t], M[6, t], M[7, t], M[8, t], M[9, t], alpha1, alpha2,
            )  # fmt: skip
            gx += ax
            gy += ay
            gz += az
        for t in range(npart):
            dx = P[0, t] - xi
            dy = P[1, t] - yi
            dz = P[2, t] - zi
            c = _pair_coefficient_b12(dx * dx + dy * dy + dz * dz, alpha1, alpha2)
            gx += c * dx
            gy += c * dy
            gz += c * dz
        for j in range(s, e):
            if j != i:
                dx = xs[j] - xi
                dy = ys[j] - yi
                dz = zs[j] - zi
                c = _pair_coefficient_b12(dx * dx + dy * dy + dz * dz, alpha1, alpha2)
                gx += c * dx
                gy += c * dy
                gz += c * dz
        o = order[i]
        fx[o] += gx
        fy[o] += gy
        fz[o] += gz


@jit
def _leaf_forces_general(s, e, xs, ys, zs, nm, M, npart, P, alpha1, beta1, alpha2, beta2, order, fx, fy, fz):
    """:func:`_leaf_forces_b12` for any exponents (``pow`` per interaction)."""
    for i in range(s, e):
        xi = xs[i]
        yi = ys[i]
        zi = zs[i]
        gx = 0.0
        gy = 0.0
        gz = 0.0
        for t in range(nm):
            ox = xi - M[1, t]
            oy = yi - M[2, t]
            oz = zi - M[3, t]
            ax, ay, az = _node_force(
                ox, oy, oz, M[0, t], M[4, t], M[5, t], M[6, t], M[7, t], M[8, t], M[9, t], alpha1, beta1
            )
            bx, by, bz = _node_force(
                ox, oy, oz, M[0, t], M[4, t], M[5, t], M[6, t], M[7, t], M[8, t], M[9, t], alpha2, beta2
            )
            gx += ax - bx
            gy += ay - by
            gz += az - bz
        for t in range(npart):
            dx = P[0, t] - xi
            dy = P[1, t] - yi
            dz = P[2, t] - zi
            c = _pair_coefficient(dx * dx + dy * dy + dz * dz, alpha1, beta1, alpha2, beta2)
            gx += c * dx
            gy += c * dy
            gz += c * dz
        for j in range(s, e):
            if j != i:
                dx = xs[j] - xi
                dy = ys[j] - yi
                dz = zs[j] - zi
                c = _pair_coefficient(dx * dx + dy * dy + dz * dz, alpha1, beta1, alpha2, beta2)
                gx += c * dx
                gy += c * dy
                gz += c * dz
        o = order[i]
        fx[o] += gx
        fy[o] += gy
        fz[o] += gz


@jit
def _leaf_potential_b12(s, e, xs, ys, zs, nm, M, npart, P, alpha1, alpha2):
    """Sum of Phi_i over the leaf's sorted particles s <= i < e (beta = 1, 2)."""
    total = 0.0
    for i in range(s, e):
        xi = xs[i]
        yi = ys[i]
        zi = zs[i]
        phi = 0.0
        for t in range(nm):
            phi += _node_potential_b12(
                xi - M[1, t], yi - M[2, t], zi - M[3, t], M[0, t],
                M[4, t], M[5, t], M[6, t], M[7, t], M[8, t], M[9, t], alpha1, alpha2,
            )  # fmt: skip
        for t in range(npart):
            dx = P[0, t] - xi
            dy = P[1, t] - yi
            dz = P[2, t] - zi
            phi += _pair_potential_b12_r2(dx * dx + dy * dy + dz * dz, alpha1, alpha2)
        for j in range(s, e):
            if j != i:
                dx = xs[j] - xi
                dy = ys[j] - yi
                dz = zs[j] - zi
                phi += _pair_potential_b12_r2(dx * dx + dy * dy + dz * dz, alpha1, alpha2)
        total += phi
    return total


@jit
def _leaf_potential_general(s, e, xs, ys, zs, nm, M, npart, P, alpha1, beta1, alpha2, beta2):
    """:func:`_leaf_potential_b12` for any exponents."""
    total = 0.0
    for i in range(s, e):
        xi = xs[i]
        yi = ys[i]
        zi = zs[i]
        phi = 0.0
        for t in range(nm):
            ox = xi - M[1, t]
            oy = yi - M[2, t]
            oz = zi - M[3, t]
            phi += _node_potential(
                ox, oy, oz, M[0, t], M[4, t], M[5, t], M[6, t], M[7, t], M[8, t], M[9, t], alpha1, beta1
            ) - _node_potential(
                ox, oy, oz, M[0, t], M[4, t], M[5, t], M[6, t], M[7, t], M[8, t], M[9, t], alpha2, beta2
            )
        for t in range(npart):
            dx = P[0, t] - xi
            dy = P[1, t] - yi
            dz = P[2, t] - zi
            r2 = dx * dx + dy * dy + dz * dz
            phi += _term_potential_r2(r2, alpha1, beta1) - _term_potential_r2(r2, alpha2, beta2)
        for j in range(s, e):
            if j != i:
                dx = xs[j] - xi
                dy = ys[j] - yi
                dz = zs[j] - zi
                r2 = dx * dx + dy * dy + dz * dz
                phi += _term_potential_r2(r2, alpha1, beta1) - _term_potential_r2(r2, alpha2, beta2)
        total += phi
    return total


@jit
def tree_forces(x, y, z, alpha1, beta1, alpha2, beta2, theta, direct_within, leaf_size, fx, fy, fz):
    """Add the near-field forces (N) to fx, fy, fz (shape (N,)) by the tree with opening
    angle ``theta`` (0 < theta < 1), pairs closer than ``direct_within`` (m) always summed
    directly. The reference exponents (1, 2) take the ``pow``-free laws (the choice is made
    once per leaf, outside the loops). Returns the numbers of node-particle interactions
    and of direct pairs (for the benchmarks)."""
    order, xs, ys, zs, count, start, end, skip, n, cx, cy, cz, q, bmax = _setup(x, y, z, leaf_size)
    b12 = beta1 == 1.0 and beta2 == 2.0
    inv_theta = 1.0 / theta
    mlist, dlist, M, P = _workspace(count, x.shape[0])
    nodes_used = 0
    pairs_used = 0
    for leaf in range(count):
        if skip[leaf] != leaf + 1:
            continue
        nm, npart = _interactions(
            leaf,
            xs,
            ys,
            zs,
            start,
            end,
            skip,
            n,
            cx,
            cy,
            cz,
            q,
            bmax,
            inv_theta,
            direct_within,
            mlist,
            dlist,
            M,
            P,
        )
        s = start[leaf]
        e = end[leaf]
        nodes_used += nm * (e - s)
        pairs_used += npart * (e - s) + (e - s) * (e - s - 1)
        if b12:
            _leaf_forces_b12(s, e, xs, ys, zs, nm, M, npart, P, alpha1, alpha2, order, fx, fy, fz)
        else:
            _leaf_forces_general(
                s, e, xs, ys, zs, nm, M, npart, P, alpha1, beta1, alpha2, beta2, order, fx, fy, fz
            )
    return nodes_used, pairs_used


@jit
def tree_potential(x, y, z, alpha1, beta1, alpha2, beta2, theta, direct_within, leaf_size):
    """Total pair potential U (J; each pair once, as ``near_field.near_field_energy``)
    by the tree: U = sum_i Phi_i / 2 with Phi_i from the same lists as the forces."""
    order, xs, ys, zs, count, start, end, skip, n, cx, cy, cz, q, bmax = _setup(x, y, z, leaf_size)
    b12 = beta1 == 1.0 and beta2 == 2.0
    inv_theta = 1.0 / theta
    mlist, dlist, M, P = _workspace(count, x.shape[0])
    total = 0.0
    for leaf in range(count):
        if skip[leaf] != leaf + 1:
            continue
        nm, npart = _interactions(
            leaf,
            xs,
            ys,
            zs,
            start,
            end,
            skip,
            n,
            cx,
            cy,
            cz,
            q,
            bmax,
            inv_theta,
            direct_within,
            mlist,
            dlist,
            M,
            P,
        )
        s = start[leaf]
        e = end[leaf]
        if b12:
            total += _leaf_potential_b12(s, e, xs, ys, zs, nm, M, npart, P, alpha1, alpha2)
        else:
            total += _leaf_potential_general(s, e, xs, ys, zs, nm, M, npart, P, alpha1, beta1, alpha2, beta2)
    return 0.5 * total


@jit
def direct_forces_of(sample, x, y, z, alpha1, beta1, alpha2, beta2, fx, fy, fz):
    """Exact near-field forces (N) on the particles ``sample`` (int64, shape (M,)) from
    all others, into fx, fy, fz (shape (M,)): O(M N), the tree's error estimate."""
    N = x.shape[0]
    b12 = beta1 == 1.0 and beta2 == 2.0
    for t in range(sample.shape[0]):
        i = sample[t]
        xi = x[i]
        yi = y[i]
        zi = z[i]
        gx = 0.0
        gy = 0.0
        gz = 0.0
        for j in range(N):
            if j != i:
                dx = x[j] - xi
                dy = y[j] - yi
                dz = z[j] - zi
                r2 = dx * dx + dy * dy + dz * dz
                if b12:
                    c = _pair_coefficient_b12(r2, alpha1, alpha2)
                else:
                    c = _pair_coefficient(r2, alpha1, beta1, alpha2, beta2)
                gx += c * dx
                gy += c * dy
                gz += c * dz
        fx[t] = gx
        fy[t] = gy
        fz[t] = gz
