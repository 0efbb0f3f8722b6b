"""Contact detection kernels [docs/model.md §3] against plain NumPy references.

``find_pair_candidates`` (a hashed cell list) must return exactly the pairs that a
brute-force test of all N(N-1)/2 pairs with the same predicate returns:

    gap <= max(c, c + push dt, 0) dt + skin min(a_i, a_j) + margin

with n = (R_j - R_i)/|R_j - R_i|, gap = |R_j - R_i| - a_i - a_j, c = (V_i - V_j) . n,
push = (A_i - A_j) . n and margin = (|A_i| + |A_j|) dt^2 when skin > 0, else 0.
The cell edge is chosen as the caller does (``ContactSolver.candidates``):
cell = 2 a_max + 2 (speed + accel dt) dt + max(skin, 0) a_max.

The wall test, ``contact_geometry`` and ``overlap_stats`` are checked against
brute force or numbers worked out by hand in the comments.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from solver.kernels.detection import (
    contact_geometry,
    find_pair_candidates,
    find_wall_candidates,
    overlap_stats,
)

# ---------------------------------------------------------------- references and helpers


def caller_cell(V, A, radius, dt, skin):
    """The cell edge ``ContactSolver.candidates`` passes to the kernel."""
    speed = float(np.sqrt((V**2).sum(axis=0)).max())
    accel = float(np.sqrt((A**2).sum(axis=0)).max())
    a_max = float(radius.max())
    cell = 2.0 * a_max + 2.0 * (speed + accel * dt) * dt + max(skin, 0.0) * a_max
    return cell if math.isfinite(cell) else 2.0 * a_max


def brute_pairs(R, V, A, radius, dt, skin):
    """(set of (i, j), slack = reach - gap per tested pair) over all i < j."""
    n = radius.size
    i, j = np.triu_indices(n, 1)
    dvec = R[:, j] - R[:, i]
    d = np.sqrt((dvec**2).sum(axis=0))
    gap = d - radius[i] - radius[j]
    nrm = dvec / d
    c = ((V[:, i] - V[:, j]) * nrm).sum(axis=0)
    push = ((A[:, i] - A[:, j]) * nrm).sum(axis=0)
    if skin > 0.0:
        amag = np.sqrt((A**2).sum(axis=0))
        margin = (amag[i] + amag[j]) * dt * dt
    else:
        margin = np.zeros(i.size)
    reach = (
        np.maximum(np.maximum(c, c + push * dt), 0.0) * dt + skin * np.minimum(radius[i], radius[j]) + margin
    )
    hit = gap <= reach
    return set(zip(i[hit].tolist(), j[hit].tolist(), strict=True)), reach - gap


def kernel_pairs(R, V, A, radius, dt, skin, cell, capacity=16):
    """Run the kernel with the caller's grow-and-retry protocol; return (set, count)."""
    out_i = np.zeros(capacity, np.int64)
    out_j = np.zeros(capacity, np.int64)
    found = find_pair_candidates(R, V, A, radius, dt, skin, cell, out_i, out_j)
    if found > capacity:
        out_i = np.zeros(found, np.int64)
        out_j = np.zeros(found, np.int64)
        again = find_pair_candidates(R, V, A, radius, dt, skin, cell, out_i, out_j)
        assert again == found
    oi, oj = out_i[:found], out_j[:found]
    assert np.all(oi < oj), "pairs must be written with i < j"
    pairs = set(zip(oi.tolist(), oj.tolist(), strict=True))
    assert len(pairs) == found, "a pair was reported twice"
    return pairs, found


def assert_matches_brute_force(R, V, A, radius, dt, skin, cell=None, clear=True):
    """Kernel set == brute-force set; ``clear``: no pair within round-off of the threshold,
    so that the comparison does not hinge on the last bit of a sum."""
    R, V, A = (np.ascontiguousarray(x, dtype=np.float64) for x in (R, V, A))
    cell = caller_cell(V, A, radius, dt, skin) if cell is None else cell
    expected, slack = brute_pairs(R, V, A, radius, dt, skin)
    if clear:
        assert np.abs(slack).min() > 1e-9, "configuration has a pair on the threshold"
    got, _ = kernel_pairs(R, V, A, radius, dt, skin, cell)
    assert got == expected, f"missing {sorted(expected - got)[:10]}, extra {sorted(got - expected)[:10]}"
    return expected


def gas(seed, n=400, box=15.0, a0=0.5, poly=0.5, offset=0.0, vel=2.0, acc=5.0):
    """Random positions (overlaps allowed), polydisperse radii a0 (1 +- poly), random V, A."""
    rng = np.random.default_rng(seed)
    R = rng.uniform(0.0, box, (3, n)) + offset
    radius = a0 * (1.0 + poly * rng.uniform(-1.0, 1.0, n))
    V = rng.normal(0.0, vel, (3, n))
    A = rng.normal(0.0, acc, (3, n))
    return R, V, A, radius


def cell_hash(cx, cy, cz, size):
    """NumPy copy of the kernel's bucket hash (int64 arithmetic, wrapping like numba)."""
    with np.errstate(over="ignore"):
        h = (cx * np.int64(73856093)) ^ (cy * np.int64(19349663)) ^ (cz * np.int64(83492791))
    return np.where(h >= 0, h % size, (-h) % size)


# ---------------------------------------------------------------- random gas


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("dt, skin", [(0.1, 1e-3), (0.3, 0.2), (0.05, 0.0), (0.1, -0.05)])
def test_gas_matches_brute_force(seed, dt, skin):
    R, V, A, radius = gas(seed)
    expected = assert_matches_brute_force(R, V, A, radius, dt, skin)
    assert len(expected) > 50  # a test with something in it


def test_gas_negative_coordinates_far_from_origin():
    # the whole box at x, y, z in [-1e4 - 30, -1e4]: negative cell indices, floor not trunc
    R, V, A, radius = gas(3, offset=-1e4 - 30.0)
    expected = assert_matches_brute_force(R, V, A, radius, 0.1, 1e-3)
    assert len(expected) > 50


def test_gas_straddling_origin():
    # cells -1 and 0 are neighbours: a wrong rounding toward zero would merge or lose them
    R, V, A, radius = gas(4, offset=-7.5)
    expected = assert_matches_brute_force(R, V, A, radius, 0.1, 1e-3)
    assert any(np.any(np.sign(R[:, i]) != np.sign(R[:, j])) for i, j in expected)


def test_larger_cells_give_the_same_set():
    # any cell at least the caller's size must give the same answer (only speed changes)
    R, V, A, radius = gas(5)
    cell = caller_cell(V, A, radius, 0.1, 1e-3)
    expected = assert_matches_brute_force(R, V, A, radius, 0.1, 1e-3)
    for factor in (1.7, 4.0, 100.0):
        got, _ = kernel_pairs(R, V, A, radius, 0.1, 1e-3, factor * cell)
        assert got == expected


def test_too_small_cell_is_caught():
    # The check can fail: with cells half the caller's size, pairs more than one cell
    # apart are never looked at, and set equality with brute force must break.
    R, V, A, radius = gas(6)
    dt, skin = 0.1, 1e-3
    expected, _ = brute_pairs(R, V, A, radius, dt, skin)
    got, _ = kernel_pairs(R, V, A, radius, dt, skin, 0.5 * caller_cell(V, A, radius, dt, skin))
    assert got < expected  # a strict subset: every pair found is real, some are missed


# ---------------------------------------------------------------- hash collisions, many cells


def test_many_cells_and_hash_collisions():
    # N = 2000 in a sparse box spanning negative and positive coordinates: ~1400 cells are
    # addressed through 2N + 1 = 4001 buckets, so distinct cells share buckets; the kernel
    # must keep them apart (no foreign particle tested, no pair reported twice).
    n = 2000
    R, V, A, radius = gas(7, n=n, box=50.0, offset=-25.0, vel=1.0, acc=2.0)
    dt, skin = 0.2, 0.05
    cell = caller_cell(V, A, radius, dt, skin)
    cells = np.floor(R / cell).astype(np.int64)
    size = 2 * n + 1
    bucket = cell_hash(cells[0], cells[1], cells[2], size)
    distinct = {tuple(c) for c in cells.T}
    by_bucket: dict[int, set] = {}
    for b, c in zip(bucket.tolist(), map(tuple, cells.T.tolist()), strict=True):
        by_bucket.setdefault(b, set()).add(c)
    shared = sum(1 for s in by_bucket.values() if len(s) > 1)
    assert len(distinct) > 1000 and shared > 100  # collisions do happen
    expected = assert_matches_brute_force(R, V, A, radius, dt, skin)
    assert len(expected) > 100


def test_crowded_cells():
    # the opposite extreme: 600 particles in a 3 x 3 x 3 block of cells (dozens per cell)
    R, V, A, radius = gas(8, n=600, box=6.0, a0=0.5, poly=0.3, vel=0.5, acc=1.0)
    expected = assert_matches_brute_force(R, V, A, radius, 0.1, 1e-3)
    assert len(expected) > 1000


# ---------------------------------------------------------------- packed configurations


def cubic_lattice(side, spacing=1.0, offset=-3.0):
    g = np.arange(side, dtype=np.float64) * spacing + offset
    x, y, z = np.meshgrid(g, g, g, indexing="ij")
    return np.stack([x.ravel(), y.ravel(), z.ravel()])


@pytest.mark.parametrize("skin", [0.0, 1e-3])
def test_cubic_lattice_of_touching_spheres_at_rest(skin):
    # a = 0.5 on an integer lattice of spacing 1 (binary-exact): nearest neighbours have
    # d = 1 exactly, so gap = 0 <= reach = skin a exactly, even with skin = 0; face
    # diagonals have gap = sqrt(2) - 1 = 0.41 > 0. dt = 0, V = A = 0: resting contact.
    # Count by hand: a side^3 lattice has 3 side^2 (side - 1) nearest-neighbour pairs.
    side = 6
    R = cubic_lattice(side)
    n = R.shape[1]
    zero = np.zeros((3, n))
    radius = np.full(n, 0.5)
    expected = assert_matches_brute_force(R, zero, zero, radius, 0.0, skin, clear=False)
    assert len(expected) == 3 * side**2 * (side - 1)


def fcc_cluster(cells, a):
    """Face-centred cubic lattice of touching spheres of radius a (12 neighbours at 2a)."""
    lat = 2.0 * math.sqrt(2.0) * a  # cube edge: face diagonal lat sqrt(2) / 2 = 2a
    basis = np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]])
    pts = [
        (np.array([i, j, k]) + b) * lat
        for i in range(cells)
        for j in range(cells)
        for k in range(cells)
        for b in basis
    ]
    return np.ascontiguousarray(np.array(pts).T) - 1.3


def test_fcc_close_packed_touching_spheres():
    # touching pairs have gap ~ 1e-16 (round-off of irrational positions), well inside
    # the skin 1e-3 a; next neighbours sit at sqrt(2) 2a: gap 0.83 a, far outside.
    # Each sphere of the inner cell has exactly 12 touching neighbours.
    a = 0.7
    R = fcc_cluster(4, a)
    n = R.shape[1]
    zero = np.zeros((3, n))
    radius = np.full(n, a)
    expected = assert_matches_brute_force(R, zero, zero, radius, 0.0, 1e-3)
    degree = np.zeros(n, int)
    for i, j in expected:
        degree[i] += 1
        degree[j] += 1
    assert degree.max() == 12
    assert (degree == 12).sum() >= 8


def test_resting_polydisperse_column_pushed_by_a_field():
    # a column of spheres resting on each other (x_{k+1} = x_k + a_k + a_{k+1}, V = 0),
    # all pushed by the same field A = (-g, 0, 0): relative push 0, margin 2 g dt^2.
    # Neighbours touch (gap ~ round-off, inside skin a and the margin); next neighbours
    # are at least 2 a_min away. With dt = 0 only the skin catches them.
    rng = np.random.default_rng(9)
    n = 40
    radius = rng.uniform(0.3, 1.2, n)
    x = np.concatenate([[-5.0], -5.0 + np.cumsum(radius[:-1] + radius[1:])])
    R = np.stack([x, np.zeros(n), np.zeros(n)])
    V = np.zeros((3, n))
    A = np.zeros((3, n))
    A[0] = -9.81
    chain = {(k, k + 1) for k in range(n - 1)}
    for dt in (0.0, 0.01):
        assert assert_matches_brute_force(R, V, A, radius, dt, 1e-3) == chain


def test_polydisperse_random_packing_with_contacts():
    # a random aggregate: each new sphere (radius 0.2 to 0.8, ratio 4) is put next to a
    # random earlier one, at a gap of -0.01 to 0.05, if it overlaps no other by more than
    # 0.01: a dense polydisperse network whose gaps are comparable with the skin and reach
    rng = np.random.default_rng(10)
    R, radius = [np.zeros(3)], [0.5]
    while len(radius) < 300:
        k = rng.integers(len(radius))
        a = rng.uniform(0.2, 0.8)
        u = rng.normal(size=3)
        p = R[k] + (radius[k] + a + rng.uniform(-0.01, 0.05)) * u / np.linalg.norm(u)
        if all(np.linalg.norm(p - q) >= a + b - 0.01 for q, b in zip(R, radius, strict=True)):
            R.append(p)
            radius.append(a)
    R = np.ascontiguousarray(np.array(R).T)
    radius = np.array(radius)
    V = rng.normal(0.0, 0.2, R.shape)
    A = rng.normal(0.0, 1.0, R.shape)
    for dt, skin in ((0.0, 0.05), (0.05, 1e-3), (0.05, 0.3)):
        expected = assert_matches_brute_force(R, V, A, radius, dt, skin)
        assert len(expected) > 100


# ---------------------------------------------------------------- buffer overflow protocol


def test_buffer_overflow_reports_the_full_count():
    R, V, A, radius = gas(11)
    dt, skin = 0.1, 1e-3
    cell = caller_cell(V, A, radius, dt, skin)
    expected, _ = brute_pairs(R, V, A, radius, dt, skin)
    total = len(expected)
    for capacity in (0, 1, 7, total - 1):
        out_i = np.full(capacity, -7, np.int64)
        out_j = np.full(capacity, -7, np.int64)
        found = find_pair_candidates(R, V, A, radius, dt, skin, cell, out_i, out_j)
        assert found == total > capacity
        # what was written is a prefix of the answer: real pairs, no garbage
        written = set(zip(out_i.tolist(), out_j.tolist(), strict=True))
        assert len(written) == capacity and written <= expected
    # the second call, with buffers of the reported size (and larger), gets them all
    for capacity in (total, 2 * total):
        out_i = np.full(capacity, -7, np.int64)
        out_j = np.full(capacity, -7, np.int64)
        found = find_pair_candidates(R, V, A, radius, dt, skin, cell, out_i, out_j)
        assert found == total
        assert set(zip(out_i[:found].tolist(), out_j[:found].tolist(), strict=True)) == expected
        assert np.all(out_i[found:] == -7)  # nothing written past the count


def test_overflow_prefix_is_the_same_order():
    # the first `capacity` pairs of an overflowing call equal those of a full call
    R, V, A, radius = gas(12)
    cell = caller_cell(V, A, radius, 0.1, 1e-3)
    full_i = np.zeros(10_000, np.int64)
    full_j = np.zeros(10_000, np.int64)
    found = find_pair_candidates(R, V, A, radius, 0.1, 1e-3, cell, full_i, full_j)
    small_i = np.zeros(25, np.int64)
    small_j = np.zeros(25, np.int64)
    assert find_pair_candidates(R, V, A, radius, 0.1, 1e-3, cell, small_i, small_j) == found
    assert np.array_equal(small_i, full_i[:25]) and np.array_equal(small_j, full_j[:25])


# ---------------------------------------------------------------- wall candidates


def brute_wall(R, V, A, radius, wall_x, facing, dt, skin):
    nx = -facing
    gap = (wall_x - R[0] - radius) if facing < 0.0 else (R[0] - radius - wall_x)
    c = V[0] * nx
    push = A[0] * nx
    return np.nonzero(gap <= np.maximum(np.maximum(c, c + push * dt), 0.0) * dt + skin * radius)[0]


@pytest.mark.parametrize("facing, wall_x", [(-1.0, 20.0), (1.0, 10.0), (1.0, -3.5), (-1.0, -1.0)])
@pytest.mark.parametrize("dt, skin", [(0.0, 1e-3), (0.5, 1e-3), (1.0, 0.1)])
def test_wall_candidates_match_brute_force(facing, wall_x, dt, skin):
    # facing = -1: particles live at x < wall_x, n = +x into the wall; facing = +1: x > wall_x.
    # Particles on both sides (some past the wall: negative gap, always candidates).
    R, V, A, radius = gas(13, n=500, box=30.0, offset=-5.0)
    out = np.full(radius.size, -1, np.int64)
    found = find_wall_candidates(R, V, A, radius, wall_x, facing, dt, skin, out)
    expected = brute_wall(R, V, A, radius, wall_x, facing, dt, skin)
    assert 0 < expected.size < radius.size
    assert np.array_equal(out[:found], expected)


def test_wall_candidates_by_hand():
    # wall at x = 0 facing +x (particles at x > 0, n = -x), radius 1, dt = 0.5, skin 0.01:
    #   0: x = 1.005, at rest              gap 0.005 <= 0.01            -> yes (skin)
    #   1: x = 1.02,  at rest              gap 0.02 > 0.01              -> no
    #   2: x = 2.0,   v = -1.9 (c = 1.9)   gap 1 <= 0.95 + 0.01?        -> no
    #   3: x = 2.0,   v = -2.0 (c = 2)     gap 1 <= 1.01                -> yes (closing)
    #   4: x = 1.5,   v = +1, A = -10      c = -1, push 10: max(-1, 4, 0) 0.5 + 0.01 >= 0.5 -> yes
    #   5: x = 1.5,   v = +1, A = 0        c = -1, max(-1, -1, 0) = 0: gap 0.5 > 0.01 -> no
    #   6: x = 0.5                          overlapping the wall, gap -0.5 -> yes
    R = np.zeros((3, 7))
    R[0] = [1.005, 1.02, 2.0, 2.0, 1.5, 1.5, 0.5]
    V = np.zeros((3, 7))
    V[0] = [0.0, 0.0, -1.9, -2.0, 1.0, 1.0, 0.0]
    A = np.zeros((3, 7))
    A[0, 4] = -10.0
    out = np.zeros(7, np.int64)
    found = find_wall_candidates(R, V, A, np.ones(7), 0.0, 1.0, 0.5, 0.01, out)
    assert out[:found].tolist() == [0, 3, 4, 6]


# ---------------------------------------------------------------- geometry and overlap


def test_contact_geometry_by_hand():
    # pair 0-1: R_0 = 0, R_1 = (3, 4, 0): d = 5, n = (0.6, 0.8, 0); radii 2 and 2.5: gap 0.5;
    #   V_0 = (1, 0, 0), V_1 = (0, -1, 0): c = (1, 1, 0) . n = 1.4;
    #   A_0 = (0, 0, 5), A_1 = (2, 0, 0): push = (-2, 0, 5) . n = -1.2;
    #   inv masses 0.5, 0.25: mu_red = 1 / 0.75 = 4/3.
    # wall, facing -1 at x = 10 (particles below it, n = +x): particle 2 at x = 7, a = 1.5:
    #   gap = 10 - 7 - 1.5 = 1.5; V_2x = 3: c = 3; A_2x = -4: push = -4; mu_red = 1 / 0.2 = 5.
    R = np.array([[0.0, 3.0, 7.0], [0.0, 4.0, 1.0], [0.0, 0.0, -2.0]])
    V = np.array([[1.0, 0.0, 3.0], [0.0, -1.0, 9.0], [0.0, 0.0, 9.0]])
    A = np.array([[0.0, 2.0, -4.0], [0.0, 0.0, 9.0], [5.0, 0.0, 9.0]])
    radius = np.array([2.0, 2.5, 1.5])
    inv_mass = np.array([0.5, 0.25, 0.2])
    ci = np.array([0, 2], np.int64)
    cj = np.array([1, -1], np.int64)
    nrm, gap, closing, push, mu_red = np.empty((3, 2)), *(np.empty(2) for _ in range(4))
    contact_geometry(ci, cj, R, V, A, radius, inv_mass, 10.0, -1.0, nrm, gap, closing, push, mu_red)
    np.testing.assert_allclose(nrm, [[0.6, 1.0], [0.8, 0.0], [0.0, 0.0]], rtol=0, atol=1e-15)
    np.testing.assert_allclose(gap, [0.5, 1.5], rtol=1e-14)
    np.testing.assert_allclose(closing, [1.4, 3.0], rtol=1e-14)
    np.testing.assert_allclose(push, [-1.2, -4.0], rtol=1e-14)
    np.testing.assert_allclose(mu_red, [4.0 / 3.0, 5.0], rtol=1e-14)
    # the same particle against a wall facing +1 at x = 4 (particles above, n = -x):
    # gap = 7 - 1.5 - 4 = 1.5, c = -3, push = +4
    contact_geometry(
        ci[1:],
        cj[1:],
        R,
        V,
        A,
        radius,
        inv_mass,
        4.0,
        1.0,
        nrm[:, :1],
        gap[:1],
        closing[:1],
        push[:1],
        mu_red[:1],
    )
    assert nrm[:, 0].tolist() == [-1.0, 0.0, 0.0]
    assert (gap[0], closing[0], push[0], mu_red[0]) == pytest.approx((1.5, -3.0, 4.0, 5.0), rel=1e-14)


def test_overlap_stats_by_hand():
    # pair (0, 1): radii 1 and 0.5 at distance 1.4: overlap (1.5 - 1.4) / 0.5 = 0.2
    # pair (2, 3): radii 1 and 1 at distance 1.9 (along (1, 2, 2)/3): 0.1 / 1 = 0.1
    # pair (4, 5): radii 1 and 1 at distance 2.5: apart, not counted
    # wall contact (1, -1): ignored however deep
    # largest 0.2, mean (0.2 + 0.1) / 2 = 0.15, count 2
    R = np.zeros((3, 6))
    R[0, 1] = 1.4
    R[:, 2] = [10.0, 10.0, 10.0]
    R[:, 3] = R[:, 2] + 1.9 * np.array([1.0, 2.0, 2.0]) / 3.0
    R[:, 4] = [-10.0, 0.0, 0.0]
    R[:, 5] = [-10.0, 2.5, 0.0]
    radius = np.array([1.0, 0.5, 1.0, 1.0, 1.0, 1.0])
    ci = np.array([0, 2, 4, 1], np.int64)
    cj = np.array([1, 3, 5, -1], np.int64)
    largest, mean, count = overlap_stats(ci, cj, R, radius)
    assert largest == pytest.approx(0.2, rel=1e-12)
    assert mean == pytest.approx(0.15, rel=1e-12)
    assert count == 2
    # no overlapping pair at all: zeros, no division by zero
    assert overlap_stats(ci[2:], cj[2:], R, radius) == (0.0, 0.0, 0)
    assert overlap_stats(ci[:0], cj[:0], R, radius) == (0.0, 0.0, 0)
