"""Scale-up to N = 10^5 (issue 12): everything but the near field is O(N) or O(N log N).

* RSA placement (``solver/state.py``) bit-identical to the all-pairs version it replaced
  (kept here as the slow reference), and at N = 10^5 in the cluster preset's packing
  fraction without overlaps, with a bounded number of distance tests per candidate;
* the first overlap of explicit lists: the same pair (lowest i, then lowest j) as the
  all-pairs test;
* the contact cell list on 10^5 particles against brute force on a random subset;
* figures of merit on 10^5 particles against plain NumPy;
* a run file with 10^5 particles on disk: chunked, compressed, read back exactly.

Every test takes seconds (the 10^5 placement about a second on a loaded machine).
"""

from __future__ import annotations

import dataclasses
import math

import h5py
import numpy as np
import pytest

import solver
from solver.contacts.detection import CandidateFinder
from solver.fom import deposited_mask, figures_of_merit
from solver.io import read_result, write_result
from solver.kernels import detection as kd
from solver.kernels.jit import jit
from solver.observers import Recorder
from solver.scene import SceneError, load_scene
from solver.state import State, _first_overlap, initial_state, random_sequential_addition

N_LARGE = 100_000
RADIUS = 0.05
#: the cluster-impact packing fraction: 1000 spheres of radius 0.05 in a sphere of radius 1
SPHERE_LARGE = (N_LARGE / 1000.0) ** (1.0 / 3.0)


# ----------------------------------------------------------------------------- references


@jit
def _rsa_place_all_pairs(candidates, radius, placed, count):
    """The placement before the grid (commit 655b824): every placed sphere is tested."""
    limit = (2.0 * radius) ** 2
    for k in range(candidates.shape[0]):
        if count == placed.shape[0]:
            break
        x = candidates[k, 0]
        y = candidates[k, 1]
        z = candidates[k, 2]
        ok = True
        for m in range(count):
            d2 = (placed[m, 0] - x) ** 2 + (placed[m, 1] - y) ** 2 + (placed[m, 2] - z) ** 2
            if d2 < limit:
                ok = False
                break
        if ok:
            placed[count, 0] = x
            placed[count, 1] = y
            placed[count, 2] = z
            count += 1
    return count


def rsa_all_pairs(count, radius, sphere_radius, center, seed, max_attempts):
    """random_sequential_addition as it was before the grid (the same candidate stream)."""
    rng = np.random.default_rng(seed)
    placed = np.empty((count, 3))
    done = 0
    tried = 0
    reach = sphere_radius - radius
    while done < count and tried < max_attempts:
        batch = min(max(4 * (count - done), 256), max_attempts - tried)
        direction = rng.normal(size=(batch, 3))
        direction /= np.linalg.norm(direction, axis=1)[:, None]
        points = direction * (reach * rng.random(batch) ** (1.0 / 3.0))[:, None]
        done = _rsa_place_all_pairs(points, radius, placed, done)
        tried += batch
    return placed[:done] + np.asarray(center)[None, :], done


@jit
def _first_overlap_all_pairs(P, radius):
    """The explicit-list overlap test before the grid: all pairs in order."""
    n = P.shape[0]
    for i in range(n):
        for j in range(i + 1, n):
            d = math.sqrt((P[i, 0] - P[j, 0]) ** 2 + (P[i, 1] - P[j, 1]) ** 2 + (P[i, 2] - P[j, 2]) ** 2)
            if d < radius[i] + radius[j] - 1e-12 * (radius[i] + radius[j]):
                return i, j, d
    return -1, -1, 0.0


def overlapping_pairs(P: np.ndarray, radius: np.ndarray) -> np.ndarray:
    """Pairs (M, 2) closer than the sum of their radii, found by the contact cell list
    (``kernels.detection``, independent of the grids under test); P (N, 3) in m."""
    R = np.ascontiguousarray(P.T)
    zeros = np.zeros_like(R)
    out_i = np.zeros(16 * P.shape[0], np.int64)
    out_j = np.zeros_like(out_i)
    found = kd.find_pair_candidates(
        R, zeros, zeros, radius, 0.0, 0.0, 2.0 * radius.max() * 1.01, out_i, out_j
    )
    assert found <= out_i.size
    i, j = out_i[:found], out_j[:found]
    d2 = ((P[i] - P[j]) ** 2).sum(axis=1)
    close = d2 < (radius[i] + radius[j]) ** 2
    return np.stack([i[close], j[close]], axis=1)


# ----------------------------------------------------------------------------- RSA


@pytest.mark.parametrize(
    ("count", "sphere_radius", "seed"),
    [
        (1, 1.0, 0),
        (10, 1.0, 3),
        (200, 0.6, 1),
        (1000, 1.0, 1),  # the cluster-impact droplet
        (1000, 1.0, 7),
        (2000, 1.0, 2),  # 25 % packing: many rejections
        (2000, 1.26, 5),
        (500, 10.0, 11),  # dilute: the grid's cell budget coarsens it
    ],
)
def test_rsa_bit_identical_to_all_pairs(count, sphere_radius, seed):
    center = (4.0, -0.5, 0.25)
    new = random_sequential_addition(count, RADIUS, sphere_radius, center, seed, 10**7)
    old, done = rsa_all_pairs(count, RADIUS, sphere_radius, center, seed, 10**7)
    assert done == count
    assert new.shape == old.shape and new.tobytes() == old.tobytes()


def test_rsa_refusal_unchanged():
    # too many spheres: both place the same number before max_attempts runs out
    count, sphere_radius, attempts = 3000, 0.8, 40_000
    _, done = rsa_all_pairs(count, RADIUS, sphere_radius, (0, 0, 0), 4, attempts)
    with pytest.raises(SceneError, match=f"placed only {done} spheres .* after {attempts} attempts"):
        random_sequential_addition(count, RADIUS, sphere_radius, (0, 0, 0), 4, attempts)


def test_rsa_large_no_overlap_and_bounded_work():
    stats = np.zeros(2, np.int64)
    center = np.array([4.0, 0.0, 0.0])
    P = random_sequential_addition(N_LARGE, RADIUS, SPHERE_LARGE, center, 1, 10**7, stats=stats)
    assert P.shape == (N_LARGE, 3) and np.isfinite(P).all()
    # all inside the droplet, none overlapping (cell-list check, not all pairs)
    reach = np.linalg.norm(P - center, axis=1)
    assert reach.max() <= SPHERE_LARGE - RADIUS + 1e-12
    assert overlapping_pairs(P, np.full(N_LARGE, RADIUS)).shape[0] == 0
    # O(1) per candidate: at packing fraction 0.125 the 27 cells of edge 2a around a
    # candidate hold 27 * 8 a^3 * 0.125 / (4/3 pi a^3) = 6.4 spheres on average
    # (all-pairs testing made about N/2 = 50 000 per candidate)
    checks, candidates = stats
    assert candidates >= N_LARGE
    assert checks / candidates < 10.0


# ----------------------------------------------------------------------------- explicit lists


def _random_list(rng, n, extent, polydisperse):
    P = rng.uniform(-extent, extent, size=(n, 3))
    radius = rng.uniform(0.01, 0.1, n) if polydisperse else np.full(n, 0.05)
    return P, radius


@pytest.mark.parametrize("polydisperse", [False, True])
@pytest.mark.parametrize(("n", "extent"), [(2, 0.1), (50, 0.5), (500, 2.0), (2000, 5.0), (2000, 20.0)])
def test_first_overlap_same_pair(n, extent, polydisperse):
    rng = np.random.default_rng(n + int(extent) + 7 * polydisperse)
    for _ in range(5):
        P, radius = _random_list(rng, n, extent, polydisperse)
        assert _first_overlap(P, radius) == _first_overlap_all_pairs(P, radius)


def test_first_overlap_special_cases():
    rng = np.random.default_rng(3)
    # no overlap at all: a packing (the large radius last, sizing the grid)
    P = random_sequential_addition(2000, RADIUS, 1.0, (0, 0, 0), 9, 10**7)
    radius = np.full(2000, RADIUS)
    assert _first_overlap(P, radius) == (-1, -1, 0.0) == _first_overlap_all_pairs(P, radius)
    # one big sphere overlapping far-off small ones: the grid is sized by the largest radius
    radius = radius * 0.1
    radius[-1] = 0.6
    assert _first_overlap(P, radius) == _first_overlap_all_pairs(P, radius)
    assert _first_overlap(P, radius)[1] == 1999
    # coincident centres, touching spheres (d = a_i + a_j: not an overlap), one far outlier
    P = np.array([[0.0, 0, 0], [0.1, 0, 0], [0.2, 0, 0], [0.2, 0, 0], [1e6, 0, 0]])
    radius = np.full(5, 0.05)
    assert _first_overlap(P, radius) == _first_overlap_all_pairs(P, radius) == (2, 3, 0.0)
    # non-finite coordinates: the all-pairs fallback
    P, radius = _random_list(rng, 300, 0.5, True)
    P[10, 1] = np.nan
    assert _first_overlap(P, radius) == _first_overlap_all_pairs(P, radius)


def test_explicit_list_scene_names_the_first_pair():
    positions = ((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.05, 0.0, 0.0), (1.02, 0.0, 0.0))
    scene = load_scene("head-on")
    scene = dataclasses.replace(
        scene,
        particles=dataclasses.replace(
            scene.particles, positions=positions, velocities=((0.0, 0.0, 0.0),) * 4
        ),
    )
    with pytest.raises(SceneError, match=r"particles 0 and 2: they overlap \(distance 0\.05 < "):
        initial_state(scene)


# ----------------------------------------------------------------------------- contacts


def test_cell_list_large_against_brute_force_subset():
    rng = np.random.default_rng(12)
    P = random_sequential_addition(N_LARGE, RADIUS, SPHERE_LARGE, (0, 0, 0), 2, 10**7)
    n = P.shape[0]
    R = np.ascontiguousarray(P.T)
    V = rng.normal(scale=5.0, size=(3, n))
    A = rng.normal(scale=100.0, size=(3, n))
    radius = np.full(n, RADIUS)
    mass = np.full(n, 1e-3)
    state = State(
        R=R,
        V=V,
        radius=radius,
        mass=mass,
        inv_mass=1.0 / mass,
        charge=np.ones(n),
        ids=np.arange(n, dtype=np.int64),
        spring_i=np.zeros(0, np.int64),
        spring_j=np.zeros(0, np.int64),
        spring_rest=np.zeros(0),
    )
    dt, skin = 2e-3, 0.1
    ci, cj = CandidateFinder(pairs=True, wall=None).candidates(state, V, A, dt, skin)
    assert ci.size > n // 10  # enough pairs for the comparison to mean something
    found = set(zip(ci.tolist(), cj.tolist(), strict=True))
    assert all(i < j for i, j in found)
    # brute force for a random subset of particles against all others (the kernel's test)
    subset = rng.choice(n, size=200, replace=False)
    uncertain = 0
    for i in subset:
        d_vec = R - R[:, i : i + 1]
        d = np.sqrt((d_vec**2).sum(axis=0))
        d[i] = np.inf
        nrm = d_vec / d
        c = ((V[:, i : i + 1] - V) * nrm).sum(axis=0)
        push = ((A[:, i : i + 1] - A) * nrm).sum(axis=0)
        a_abs = np.sqrt((A**2).sum(axis=0))
        margin = (a_abs[i] + a_abs) * dt * dt
        reach = np.maximum(np.maximum(c, c + push * dt), 0.0) * dt + skin * RADIUS + margin
        gap = d - 2.0 * RADIUS
        expected = set(np.flatnonzero(gap <= reach).tolist())
        # rounding may decide pairs within 1e-12 m of the reach either way
        ties = set(np.flatnonzero(np.abs(gap - reach) < 1e-12).tolist())
        uncertain += len(ties)
        got = {j for a, j in found if a == i} | {a for a, j in found if j == i}
        assert got - ties == expected - ties
    assert uncertain == 0  # none expected with random velocities


# ----------------------------------------------------------------------------- figures of merit


def test_figures_of_merit_large_against_numpy():
    rng = np.random.default_rng(5)
    P = rng.normal(size=(N_LARGE, 3)) * [0.3, 1.0, 2.0] + [5.5, 0.1, -0.2]
    m = rng.uniform(1e-3, 2e-3, N_LARGE)
    d_tar, initial, removed = 2.0, 120_000, 20_000
    fom = figures_of_merit(P, m, d_tar, initial, removed)
    x = P[:, 0]
    d = np.sqrt(P[:, 1] ** 2 + P[:, 2] ** 2)
    expected = {
        "count": N_LARGE,
        "removed": removed,
        "deposition_fraction": np.sum(d <= d_tar) / initial,
        "mean_x": np.mean(x),
        "var_x": np.var(x),
        "std_x": np.std(x),
        "mean_d": np.mean(d),
        "var_d": np.var(d),
        "std_d": np.std(d),
    }
    for name, values in (("x", x), ("d", d)):
        mean = np.average(values, weights=m)
        var = np.average((values - mean) ** 2, weights=m)
        expected[f"skew_{name}"] = np.average((values - mean) ** 3, weights=m) / var**1.5
        expected[f"kurt_{name}"] = np.average((values - mean) ** 4, weights=m) / var**2
    assert set(fom) == set(expected)
    for key, value in expected.items():
        assert fom[key] == pytest.approx(value, rel=1e-10, abs=1e-13), key
    radius = np.full(N_LARGE, 0.05)
    assert np.array_equal(deposited_mask(P, radius, 6.0, -1, 1e-3), 6.0 - x - radius <= 1e-3 * radius)


def test_recorder_traces_follow_ids_through_removals():
    scene = load_scene("cluster-impact")
    scene = dataclasses.replace(scene, output=dataclasses.replace(scene.output, trace=(0, 7, 99_999)))
    n = N_LARGE
    ids = np.arange(n, dtype=np.int64)
    R = np.arange(3 * n, dtype=float).reshape(3, n)
    state = State(R, -R, np.ones(n), np.ones(n), np.ones(n), np.ones(n), ids, *([np.zeros(0, np.int64)] * 3))
    rec = Recorder(scene)
    rec.start(state)
    state.t = 1.0
    rec.step(state, 1)
    keep = np.ones(n, bool)
    keep[[3, 7, 500]] = False  # particle 7 leaves, the others shift
    state.keep(keep)
    state.t = 2.0
    rec.step(state, 2)
    traces = rec.traces()
    assert traces[0].shape == (3, 7) and traces[7].shape == (2, 7) and traces[99_999].shape == (3, 7)
    assert traces[99_999][-1, 1] == 99_999.0 and traces[99_999][-1, 4] == -99_999.0
    assert traces[0][-1, 2] == n


# ----------------------------------------------------------------------------- HDF5 output


def test_run_file_large_chunked_compressed(tmp_path):
    small = solver.run(load_scene("head-on"))
    rng = np.random.default_rng(8)
    n = N_LARGE
    scene = load_scene("cluster-impact")
    scene = dataclasses.replace(
        scene,
        particles=dataclasses.replace(scene.particles, count=n, sphere_radius=SPHERE_LARGE),
    )
    positions = rng.normal(size=(n, 3))
    velocities = rng.normal(size=(n, 3))
    ids = np.arange(n, dtype=np.int64)
    snapshots = [(0.01 * k, ids.copy(), positions + k, velocities - k) for k in range(2)]
    big = dataclasses.replace(
        small,
        scene=scene,
        positions=positions,
        velocities=velocities,
        radii=np.full(n, RADIUS),
        masses=np.full(n, 1e-3),
        ids=ids,
        removed_ids=np.arange(n, n + 500, dtype=np.int64),
        snapshots=snapshots,
        traces={0: rng.normal(size=(5000, 7)), 17: rng.normal(size=(5000, 7))},
        dt_series=rng.uniform(1e-6, 1e-4, 20_000),
    )
    path = write_result(big, tmp_path / "large.h5")
    data = read_result(path)
    final = data["final"]
    for name in ("positions", "velocities", "radii", "masses", "ids", "removed_ids"):
        assert np.array_equal(final[name], getattr(big, name)), name
    assert np.array_equal(data["dt"], big.dt_series)
    assert data["snapshots"] == 2
    for pid, rows in big.traces.items():
        assert np.array_equal(data["traces"][pid], rows)
    with h5py.File(path, "r") as f:
        growing = [f"final/{k}" for k in final] + ["steps/dt", "ledger", "traces/0", "traces/17"]
        growing += [
            f"snapshots/{k:06d}/{name}" for k in range(2) for name in ("ids", "positions", "velocities")
        ]
        for name in growing:
            ds = f[name]
            assert ds.compression == "gzip" and ds.shuffle and ds.chunks is not None, name
            assert ds.chunks[1:] == ds.shape[1:]  # whole rows
        assert np.array_equal(f["snapshots/000001/positions"][()], positions + 1)
        assert np.array_equal(f["snapshots/000001/ids"][()], ids)
        # the metadata stays as it was: attributes
        assert f.attrs["format"] == "solver-run-1" and "json" in f["summary"].attrs
        # compressed: the ids and the constant radii and masses shrink to almost nothing
        for name in ("final/ids", "final/radii", "final/masses", "snapshots/000000/ids"):
            assert f[name].id.get_storage_size() < 0.05 * f[name].nbytes, name
    assert data["scene"] == scene
