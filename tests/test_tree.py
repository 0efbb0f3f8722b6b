"""The Barnes-Hut tree of the near field [docs/model.md §2.6] against the direct sum.

Exact expectations: node moments and the multipole law against direct sums over the
node's particles (quadrupole truncation error falling as (b/D)^3), the potential's
gradient equal to the force, the tree at a vanishing opening angle equal to the direct
sum to round-off and at theta = 0 the direct kernel itself, errors falling as theta
shrinks on random and packed clusters (N = 2000), the net force inside the error
bound, the ledger energy, auto's choice, and a 64-sphere trajectory against REBOUND.
"""

from __future__ import annotations

import numpy as np
import pytest

import solver
from solver import near_field as nfm
from solver.kernels import near_field as nf
from solver.kernels import tree
from solver.laws import near_field as laws
from solver.state import initial_state, random_sequential_addition

A1, B1, A2, B2 = 0.5, 1.0, 0.25, 2.0


def cluster(kind: str, n: int = 2000, seed: int = 3) -> np.ndarray:
    """(3, n) positions: 'random' uniform in a ball (no spacing), 'packed' RSA spheres of
    radius 0.05 at the reference packing fraction, 'dense' RSA at 2x that packing, 'fcc' a
    lattice at nearest-neighbour distance 0.1 (the spheres touch)."""
    rng = np.random.default_rng(seed)
    if kind == "random":
        d = rng.normal(size=(n, 3))
        d /= np.linalg.norm(d, axis=1)[:, None]
        P = d * (rng.random(n) ** (1 / 3))[:, None] * (n / 1000) ** (1 / 3)
    elif kind == "packed":
        P = random_sequential_addition(n, 0.05, (n / 1000) ** (1 / 3), [0, 0, 0], seed, 10**8)
    elif kind == "dense":
        P = random_sequential_addition(n, 0.05, (n / 2000) ** (1 / 3), [0, 0, 0], seed, 10**8)
    else:
        m = int(np.ceil((n / 4) ** (1 / 3)))
        base = np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]])
        cells = np.array([[i, j, k] for i in range(m) for j in range(m) for k in range(m)], float)
        P = ((cells[:, None, :] + base[None]).reshape(-1, 3) * 0.1 * np.sqrt(2))[:n]
    return np.ascontiguousarray(np.asarray(P, float).T)


def direct(R):
    F = np.zeros_like(R)
    nf.near_field_b12(R[0], R[1], R[2], A1, A2, F[0], F[1], F[2])
    return F


def by_tree(R, theta, within=0.2, leaf=16):
    F = np.zeros_like(R)
    tree.tree_forces(R[0], R[1], R[2], A1, B1, A2, B2, theta, within, leaf, F[0], F[1], F[2])
    return F


def errors(F, G):
    rel = np.linalg.norm(F - G, axis=0) / np.linalg.norm(G, axis=0)
    return float(np.median(rel)), float(np.percentile(rel, 99))


# ------------------------------------------------------------------------ the tree itself


@pytest.mark.parametrize("kind", ["random", "packed", "fcc"])
def test_every_particle_in_one_leaf_and_skip_pointers_close_subtrees(kind):
    R = cluster(kind, 3000)
    order, codes = tree.morton_order(*R)
    assert np.all(np.diff(codes) >= 0) and np.array_equal(np.sort(order), np.arange(R.shape[1]))
    count, start, end, skip = tree.build(codes, 16)
    leaves = skip == np.arange(count) + 1
    covered = np.zeros(R.shape[1], int)
    for s, e in zip(start[leaves], end[leaves], strict=True):
        covered[s:e] += 1
        assert e - s <= 16 or codes[s] == codes[e - 1]
    assert np.all(covered == 1)
    assert start[0] == 0 and end[0] == R.shape[1] and skip[0] == count
    for k in np.flatnonzero(~leaves):  # an inner node's range is the union of its children's
        child, pos = k + 1, start[k]
        while child < skip[k]:
            assert start[child] == pos
            pos = end[child]
            child = skip[child]
        assert pos == end[k]


def test_moments_equal_direct_sums_over_the_node():
    R = cluster("packed", 1000)
    order, codes = tree.morton_order(*R)
    xs, ys, zs = (c[order] for c in R)
    count, start, end, skip = tree.build(codes, 8)
    n, cx, cy, cz, q, bmax = tree.moments(xs, ys, zs, start, end)
    for k in (0, 1, count // 2, count - 1):
        P = np.stack([xs, ys, zs])[:, start[k] : end[k]]
        c = P.mean(axis=1)
        s = P - c[:, None]
        Q = s @ s.T
        assert n[k] == P.shape[1]
        np.testing.assert_allclose([cx[k], cy[k], cz[k]], c, rtol=0, atol=1e-13)
        np.testing.assert_allclose(
            q[:, k], [Q[0, 0], Q[0, 1], Q[0, 2], Q[1, 1], Q[1, 2], Q[2, 2]], atol=1e-12
        )
        assert bmax[k] == pytest.approx(np.linalg.norm(s, axis=0).max(), rel=1e-12)


# ------------------------------------------------------------------------ the node law


def _node(seed=1, count=30):
    src = np.random.default_rng(seed).normal(size=(count, 3)) * 0.3
    c = src.mean(axis=0)
    s = src - c
    Q = s.T @ s
    return src, c, (Q[0, 0], Q[0, 1], Q[0, 2], Q[1, 1], Q[1, 2], Q[2, 2])


def _exact_on(r, src, a1, b1, a2, b2):
    d = src - r
    dd = np.linalg.norm(d, axis=1)
    return (((a1 * dd**-b1 - a2 * dd**-b2) / dd)[:, None] * d).sum(axis=0)


@pytest.mark.parametrize("b1, b2", [(1.0, 2.0), (1.5, 3.0), (0.5, 2.5)])
def test_node_force_truncation_error_falls_as_the_cube_of_size_over_distance(b1, b2):
    src, c, q = _node()
    n = len(src)
    direction = np.array([1.0, 0.7, -0.3]) / np.linalg.norm([1.0, 0.7, -0.3])
    errs = []
    for D in (4.0, 8.0, 16.0):
        x = direction * D
        exact = _exact_on(c + x, src, A1, b1, A2, b2)
        got = np.array(laws.node_force(*x, n, *q, A1, b1)) - np.array(laws.node_force(*x, n, *q, A2, b2))
        errs.append(np.linalg.norm(got - exact) / np.linalg.norm(exact))
    # quadrupole order: the remainder is the octupole, (b/D)^3 relative, so x8 per doubling
    assert 6.0 < errs[0] / errs[1] < 10.0 and 6.0 < errs[1] / errs[2] < 10.0
    assert errs[0] < 1e-3


def test_node_force_b12_is_the_general_law_at_beta_1_and_2():
    _, _, q = _node()
    for x in ([3.0, 1.0, -2.0], [0.5, 7.0, 0.2]):
        general = np.array(laws.node_force(*x, 30, *q, A1, 1.0)) - np.array(
            laws.node_force(*x, 30, *q, A2, 2.0)
        )
        np.testing.assert_allclose(laws.node_force_b12(*x, 30, *q, A1, A2), general, rtol=1e-13)


def test_node_force_is_minus_the_gradient_of_node_potential():
    _, _, q = _node()
    x = np.array([2.0, -1.5, 1.0])
    h = 1e-5

    def u(p):
        return laws.node_potential(*p, 30, *q, A1, B1) - laws.node_potential(*p, 30, *q, A2, B2)

    grad = np.array([(u(x + h * e) - u(x - h * e)) / (2 * h) for e in np.eye(3)])
    force = np.array(laws.node_force(*x, 30, *q, A1, B1)) - np.array(laws.node_force(*x, 30, *q, A2, B2))
    np.testing.assert_allclose(force, -grad, rtol=1e-7)


def test_node_potential_converges_to_the_exact_sum():
    src, c, q = _node()
    for D, bound in ((4.0, 1e-3), (16.0, 2e-5)):
        x = np.array([0.0, D, 0.0])
        d = np.linalg.norm(src - (c + x), axis=1)
        exact = (A1 * np.log(d) + A2 / d).sum()
        got = laws.node_potential(*x, 30, *q, A1, B1) - laws.node_potential(*x, 30, *q, A2, B2)
        assert abs(got - exact) < bound * abs(exact)


# ------------------------------------------------------------------------ tree vs direct


@pytest.mark.parametrize("kind", ["random", "packed", "dense", "fcc"])
def test_tree_error_falls_as_theta_shrinks(kind):
    R = cluster(kind)
    F = direct(R)
    found = [errors(by_tree(R, theta), F) for theta in (0.8, 0.6, 0.4, 0.2)]
    medians = [m for m, _ in found]
    p99s = [p for _, p in found]
    assert all(a >= b for a, b in zip(medians, medians[1:], strict=False)), medians
    assert all(a >= b for a, b in zip(p99s, p99s[1:], strict=False)), p99s
    assert medians[-1] < medians[0] / 10


@pytest.mark.parametrize("kind", ["random", "packed", "dense"])
def test_the_default_theta_meets_the_targets_on_irregular_clusters(kind):
    """A regular lattice is the tree's worst case (its nodes' centroids line up): there
    theta 0.4 gives a median 1.1e-3; ``auto`` calibrates theta for the actual positions
    (next test)."""
    R = cluster(kind)
    theta = solver.scene.NearField().theta
    median, p99 = errors(by_tree(R, theta), direct(R))
    assert median <= nfm.TARGET_MEDIAN and p99 <= nfm.TARGET_P99, (median, p99)


@pytest.mark.parametrize("kind", ["packed", "fcc"])
def test_auto_calibrates_theta_to_the_targets(kind):
    R = cluster(kind, nfm.TREE_CROSSOVER_N)
    radii = np.full(R.shape[1], 0.05)
    P = [list(map(float, p)) for p in R.T]
    scene = solver.load_scene(
        "cluster-impact",
        {
            "particles.generator": "list",
            "particles.positions": P,
            "particles.count": 0,
            "particles.radii": radii.tolist(),
            "particles.velocities": [],
            "near_field.method": "auto",
            "output.trace": [],
        },
    )
    state = initial_state(scene)
    force = nfm.near_field_force(scene, state)
    info = force.info
    assert info["method"] == "tree"
    median, p99 = errors(by_tree(R, info["theta"], 4 * 0.05, 16), direct(R))
    assert median <= nfm.TARGET_MEDIAN and p99 <= nfm.TARGET_P99, (info["theta"], median, p99)


def test_tree_with_every_node_opened_is_the_direct_sum_to_round_off():
    R = cluster("packed")
    np.testing.assert_allclose(by_tree(R, 1e-9), direct(R), rtol=1e-11, atol=1e-12)


def test_theta_zero_is_the_direct_kernel_exactly():
    scene = solver.load_scene("cluster-impact", {"near_field.method": "tree", "near_field.theta": 0.0})
    state = initial_state(scene)
    force = nfm.near_field_force(scene, state)
    assert force.info["method"] == "direct"
    F = np.zeros_like(state.R)
    force(state.R, state.V, np.ones(state.count), F)
    assert np.array_equal(F, direct(state.R))


def test_general_exponents_by_tree():
    R = cluster("packed")
    b1, b2 = 1.5, 3.0
    F = np.zeros_like(R)
    nf.near_field_general(R[0], R[1], R[2], A1, b1, A2, b2, F[0], F[1], F[2])
    G = np.zeros_like(R)
    # a steeper law converges more slowly in theta: 0.3 for the targets here
    tree.tree_forces(R[0], R[1], R[2], A1, b1, A2, b2, 0.3, 0.2, 16, G[0], G[1], G[2])
    median, p99 = errors(G, F)
    assert median < 1e-3 and p99 < 1e-2


@pytest.mark.parametrize("kind", ["random", "packed"])
def test_net_force_per_particle_is_below_the_error_bound(kind):
    """Direct pairs cancel exactly; the tree's do not. |sum F| / N <= mean |dF| always;
    the check is that it stays below the stated target relative to the typical force."""
    R = cluster(kind)
    F = direct(R)
    G = by_tree(R, 0.6)
    typical = np.median(np.linalg.norm(F, axis=0))
    net_direct = np.linalg.norm(F.sum(axis=1)) / R.shape[1]
    net_tree = np.linalg.norm(G.sum(axis=1)) / R.shape[1]
    assert net_direct < 1e-12 * typical
    assert net_tree <= np.mean(np.linalg.norm(G - F, axis=0)) + 1e-15
    assert net_tree < nfm.TARGET_MEDIAN * typical


def test_tree_potential_against_the_exact_energy():
    R = cluster("packed")
    exact = nf.near_field_energy(R[0], R[1], R[2], A1, B1, A2, B2)
    # measured: 6.8e-5 at theta 0.6, 1.4e-6 at 0.4, 1.0e-6 at 0.2 (the total is a sum of
    # N^2 / 2 logarithms: the error is far below the per-particle force error)
    for theta, bound in ((0.6, 2e-4), (0.4, 1e-5)):
        got = tree.tree_potential(R[0], R[1], R[2], A1, B1, A2, B2, theta, 0.2, 16)
        assert got == pytest.approx(exact, rel=bound)


def test_error_estimate_matches_the_full_comparison():
    R = cluster("packed")
    F = direct(R)
    G = by_tree(R, 0.6)
    law = solver.load_scene("cluster-impact").near_field
    full = errors(G, F)
    est = nfm.error_estimate(R, G, law, sample=R.shape[1])
    assert est["error_median"] == pytest.approx(full[0], rel=1e-9)
    assert est["error_p99"] == pytest.approx(full[1], rel=1e-9)
    sampled = nfm.error_estimate(R, G, law, sample=256)
    assert 0.5 * full[0] < sampled["error_median"] < 2.0 * full[0]


# ------------------------------------------------------------------------ scenes


def test_auto_takes_direct_below_the_crossover_and_a_calibrated_tree_above():
    small = solver.load_scene("cluster-impact", {"near_field.method": "auto"})
    force = nfm.near_field_force(small, initial_state(small))
    assert force.info["method"] == "direct" and force.info["chosen_by"].startswith("auto")
    n = nfm.TREE_CROSSOVER_N
    big = solver.load_scene(
        "cluster-impact",
        {"near_field.method": "auto", "particles.count": n, "particles.sphere_radius": (n / 1000) ** (1 / 3)},
    )
    force = nfm.near_field_force(big, initial_state(big))
    info = force.info
    assert info["method"] == "tree" and 0.0 < info["theta"] <= nfm.AUTO_THETA_START
    assert info["error_median"] <= nfm.TARGET_MEDIAN and info["error_p99"] <= nfm.TARGET_P99


def test_a_tree_scene_books_the_tree_energy_in_the_ledger():
    over = {
        "near_field.method": "tree",
        "particles.count": 300,
        "particles.sphere_radius": 0.67,
        "duration": 0.002,
    }
    run = solver.run(solver.load_scene("cluster-impact", over))
    exact = solver.run(solver.load_scene("cluster-impact", {**over, "near_field.method": "direct"}))
    rows_tree = np.asarray(run.ledger["rows"])
    rows_direct = np.asarray(exact.ledger["rows"])
    column = list(run.ledger["columns"]).index("near_field")
    assert run.near_field["method"] == "tree" and exact.near_field["method"] == "direct"
    # 4e-5 measured (300 particles, theta 0.4): the tree's own energy, not the O(N^2) sum
    np.testing.assert_allclose(rows_tree[0, column], rows_direct[0, column], rtol=1e-4)
    assert rows_tree[0, column] != rows_direct[0, column]


@pytest.mark.parametrize(
    "key, value, allowed",
    [
        ("near_field.method", "fmm", "'direct', 'tree', 'auto'"),
        ("near_field.theta", 1.0, "< 1"),
        ("near_field.theta", -0.1, ">= 0"),
        ("near_field.leaf_size", 0, ">= 1"),
        ("near_field.direct_within", -1.0, ">= 0"),
    ],
)
def test_bad_tree_settings_are_refused_naming_the_key(key, value, allowed):
    with pytest.raises(solver.SceneError) as err:
        solver.load_scene("cluster-impact", {key: value})
    message = str(err.value)
    assert key in message and allowed in message and "\n" not in message


# ------------------------------------------------------------------------ a trajectory


def test_contact_free_cluster_with_the_tree_against_rebound():
    """The 64-sphere cluster of verify/cases/cluster_rebound.py, phi = 1/2 at dt = 0.005:
    with the tree its end-time error against REBOUND stays within the direct run's error
    plus the tree's own bound, (1/2) T^2 max|dF| / m from the measured force error."""
    from verify.cases import cluster_rebound as cr
    from verify.common import MASS

    P, V = cr.initial()
    ref = cr.reference(P, V, True)
    extra = {"integrator.method": "fixed-phi", "integrator.phi": 0.5}
    tree_keys = {"near_field.method": "tree", "near_field.theta": 0.6, "near_field.leaf_size": 4}
    direct_run = solver.run(solver.load_scene("head-on", cr.settings(P, V, 0.005, True, extra)))
    tree_run = solver.run(
        solver.load_scene("head-on", cr.settings(P, V, 0.005, True, {**extra, **tree_keys}))
    )
    assert direct_run.status == tree_run.status == "done"
    info = tree_run.near_field
    assert info["method"] == "tree" and info["error_median"] > 0.0  # the tree did approximate
    R0 = np.ascontiguousarray(P.T)
    F0 = direct(R0)
    bound = 0.5 * cr.DURATION**2 * 2.0 * info["error_max"] * np.linalg.norm(F0, axis=0).max() / MASS

    def err(res):
        return np.max(np.linalg.norm(res.positions - ref["positions"], axis=1))

    assert err(tree_run) <= err(direct_run) + bound
    assert np.max(np.linalg.norm(tree_run.positions - direct_run.positions, axis=1)) <= bound


def test_b12_potential_laws_equal_the_general_ones():
    _, _, q = _node()
    for x in ([3.0, 1.0, -2.0], [0.5, 7.0, 0.2]):
        general = laws.node_potential(*x, 30, *q, A1, 1.0) - laws.node_potential(*x, 30, *q, A2, 2.0)
        assert laws.node_potential_b12(*x, 30, *q, A1, A2) == pytest.approx(general, rel=1e-13)
    for r2 in (0.01, 1.0, 7.3):
        general = laws.term_potential_r2(r2, A1, 1.0) - laws.term_potential_r2(r2, A2, 2.0)
        assert laws.pair_potential_b12_r2(r2, A1, A2) == pytest.approx(general, rel=1e-13, abs=1e-15)


def test_tree_potential_of_general_exponents():
    R = cluster("packed")
    b1, b2 = 1.5, 3.0
    exact = nf.near_field_energy(R[0], R[1], R[2], A1, b1, A2, b2)
    got = tree.tree_potential(R[0], R[1], R[2], A1, b1, A2, b2, 0.3, 0.2, 16)
    assert got == pytest.approx(exact, rel=1e-4)


_PLAIN = """
import json, sys, numpy as np
from solver.kernels import tree
R = np.asarray(json.loads(sys.stdin.read()))
F = np.zeros_like(R)
tree.tree_forces(R[0], R[1], R[2], 0.5, 1.0, 0.25, 2.0, 0.6, 0.1, 4, F[0], F[1], F[2])
G = np.zeros_like(R)
tree.tree_forces(R[0], R[1], R[2], 0.5, 1.5, 0.25, 3.0, 0.6, 0.1, 4, G[0], G[1], G[2])
U = tree.tree_potential(R[0], R[1], R[2], 0.5, 1.0, 0.25, 2.0, 0.6, 0.1, 4)
print(json.dumps({"F": F.tolist(), "G": G.tolist(), "U": U}))
"""


def test_compiled_tree_equals_the_plain_python_tree():
    """The tree kernels with NUMBA_DISABLE_JIT=1 (the readable Python they are written in)
    give the compiled results to round-off (fastmath reassociates sums)."""
    import json
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    R = cluster("packed", 150)
    out = {}
    for disable in ("0", "1"):
        env = {**os.environ, "PYTHONPATH": str(root), "NUMBA_DISABLE_JIT": disable}
        done = subprocess.run(
            [sys.executable, "-c", _PLAIN], input=json.dumps(R.tolist()), capture_output=True,
            text=True, env=env, check=True, timeout=600,
        )  # fmt: skip
        out[disable] = json.loads(done.stdout)
    for key in ("F", "G"):
        np.testing.assert_allclose(out["0"][key], out["1"][key], rtol=1e-9, atol=1e-12)
    assert out["0"]["U"] == pytest.approx(out["1"]["U"], rel=1e-12)
    assert np.abs(np.asarray(out["0"]["F"])).max() > 0
