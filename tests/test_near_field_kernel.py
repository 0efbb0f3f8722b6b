"""Tests of solver.kernels.near_field (pair law of docs/model.md §2)."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from solver.kernels.near_field import _rsqrt as rsqrt_fma
from solver.kernels.near_field import (
    near_field_augment,
    near_field_b12,
    near_field_energy,
    near_field_general,
    near_field_reference,
)

A1, B1, A2, B2 = 0.5, 1.0, 0.25, 2.0


def split(pos):
    return tuple(np.ascontiguousarray(pos[:, k]) for k in range(3))


def forces_b12(pos, a1=A1, a2=A2):
    f = [np.zeros(len(pos)) for _ in range(3)]
    near_field_b12(*split(pos), a1, a2, *f)
    return np.stack(f, axis=1)


def forces_general(pos, a1=A1, b1=B1, a2=A2, b2=B2):
    f = [np.zeros(len(pos)) for _ in range(3)]
    near_field_general(*split(pos), a1, b1, a2, b2, *f)
    return np.stack(f, axis=1)


def energy(pos, a1=A1, b1=B1, a2=A2, b2=B2):
    return near_field_energy(*split(pos), a1, b1, a2, b2)


def random_positions(n, seed, scale=1.0):
    rng = np.random.default_rng(seed)
    return rng.uniform(-1.0, 1.0, size=(n, 3)) * scale


def max_rel(a, b):
    return np.abs(a - b).max() / np.abs(b).max()


# (a) hand-derived three-particle configuration --------------------------------------
#
# r0 = (0,0,0), r1 = (1,0,0), r2 = (0,2,0); pair magnitude f(d) = 0.5/d - 0.25/d^2,
# force on i is f(d) n_ij with n_ij = (r_j - r_i)/d.
#   pair 0-1: d = 1,       f = 0.5 - 0.25 = 0.25,    n01 = (1,0,0)
#             F0 += (0.25, 0, 0),        F1 += (-0.25, 0, 0)
#   pair 0-2: d = 2,       f = 0.25 - 0.0625 = 0.1875, n02 = (0,1,0)
#             F0 += (0, 0.1875, 0),      F2 += (0, -0.1875, 0)
#   pair 1-2: d = sqrt 5,  f = 0.5/sqrt5 - 0.05,     n12 = (-1,2,0)/sqrt5
#             f n12 = (0.1 - 0.05/sqrt5)(-1,2,0) = c (-1,2,0), c = 0.1 - 0.01 sqrt5
#             F1 += (-c, 2c, 0),         F2 += (c, -2c, 0)
C = 0.1 - 0.01 * math.sqrt(5.0)
THREE = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 2.0, 0.0]])
THREE_FORCES = np.array(
    [
        [0.25, 0.1875, 0.0],
        [-0.25 - C, 2.0 * C, 0.0],
        [C, -0.1875 - 2.0 * C, 0.0],
    ]
)


@pytest.mark.parametrize("forces", [forces_b12, forces_general], ids=["b12", "general"])
def test_three_particles_by_hand(forces):
    np.testing.assert_allclose(forces(THREE), THREE_FORCES, rtol=0, atol=1e-12)


@pytest.mark.parametrize("forces", [forces_b12, forces_general], ids=["b12", "general"])
def test_three_particles_any_order(forces):
    perm = [2, 0, 1]  # other rows go through the other code path of near_field_b12
    np.testing.assert_allclose(forces(THREE[perm]), THREE_FORCES[perm], rtol=0, atol=1e-12)


def test_reference_three_particles_by_hand():
    np.testing.assert_allclose(near_field_reference(THREE, A1, B1, A2, B2), THREE_FORCES, rtol=0, atol=1e-12)


def test_kernels_add_into_force_arrays():
    fx, fy, fz = np.ones(3), np.full(3, 2.0), np.full(3, -1.0)
    near_field_b12(*split(THREE), A1, A2, fx, fy, fz)
    np.testing.assert_allclose(np.stack([fx, fy, fz], 1), THREE_FORCES + [1.0, 2.0, -1.0], atol=1e-12)
    fx, fy, fz = np.ones(3), np.full(3, 2.0), np.full(3, -1.0)
    near_field_general(*split(THREE), A1, B1, A2, B2, fx, fy, fz)
    np.testing.assert_allclose(np.stack([fx, fy, fz], 1), THREE_FORCES + [1.0, 2.0, -1.0], atol=1e-12)


# (b) random configurations ---------------------------------------------------------


@pytest.mark.parametrize("n", [50, 51])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_b12_general_reference_agree(n, seed):
    pos = random_positions(n, seed, scale=2.0)
    ref = near_field_reference(pos, A1, B1, A2, B2)
    assert max_rel(forces_b12(pos), ref) < 1e-12
    assert max_rel(forces_general(pos), ref) < 1e-12
    assert max_rel(forces_b12(pos), forces_general(pos)) < 1e-12


@pytest.mark.parametrize("scale", [1e-6, 1.0, 1e6])
def test_b12_full_double_accuracy(scale):
    # N = 400 spans the vectorised loop and its scalar remainder; tolerance 1e-13
    pos = random_positions(400, 7, scale=scale)
    a1, a2 = 0.5 * scale, 0.25 * scale**2  # keeps both terms of comparable size
    ref = near_field_reference(pos, a1, 1.0, a2, 2.0)
    assert max_rel(forces_b12(pos, a1, a2), ref) < 1e-13


def test_rsqrt_refinement_is_double_precise():
    # the FMA-only 1/sqrt used for half of the pairs of near_field_b12: <= 2 ulp
    r2 = np.logspace(-36, 36, 2001)
    q = np.array([rsqrt_fma(v) for v in r2])
    exact = 1.0 / np.sqrt(r2.astype(np.longdouble))
    assert float(np.abs((q - exact) / exact).max()) < 2 * 2.0**-53


def test_b12_rsqrt_row_per_pair_accuracy():
    # particle 1 is a "row b" of near_field_b12 (rsqrt path, vectorised for its 401
    # partners j >= 2, all on one side so the terms do not cancel); compare with an
    # extended-precision sum, relative to the sum of |terms|
    rng = np.random.default_rng(21)
    n = 403
    pos = np.empty((n, 3))
    pos[0] = (-5.0, 0.3, 0.0)
    pos[1] = 0.0
    pos[2:] = rng.uniform([1.0, -1.0, -1.0], [3.0, 1.0, 1.0], (n - 2, 3))
    f = forces_b12(pos)
    p = pos.astype(np.longdouble)
    dr = np.delete(p - p[1], 1, axis=0)
    d = np.sqrt((dr**2).sum(axis=1))
    terms = ((A1 / d - A2 / d**2) / d)[:, None] * dr
    err = (f[1] - terms.sum(axis=0)) / np.abs(terms).sum(axis=0)
    assert float(np.abs(err).max()) < 1e-15


@pytest.mark.parametrize("betas", [(0.7, 2.3), (1.5, 3.25), (-0.5, 1.0)])
def test_general_non_integer_betas(betas):
    b1, b2 = betas
    pos = random_positions(50, 3, scale=2.0)
    ref = near_field_reference(pos, A1, b1, A2, b2)
    assert max_rel(forces_general(pos, A1, b1, A2, b2), ref) < 1e-12


@pytest.mark.parametrize("n", [0, 1, 2])
def test_tiny_systems(n):
    pos = random_positions(n, 5) if n else np.zeros((0, 3))
    ref = near_field_reference(pos, A1, B1, A2, B2) if n else np.zeros((0, 3))
    np.testing.assert_allclose(forces_b12(pos), ref, atol=1e-12)
    np.testing.assert_allclose(forces_general(pos), ref, atol=1e-12)


# (c) Newton's third law ------------------------------------------------------------


@pytest.mark.parametrize("forces", [forces_b12, forces_general], ids=["b12", "general"])
def test_total_force_vanishes(forces):
    pos = random_positions(101, 11, scale=3.0)
    f = forces(pos)
    assert np.abs(f).max() > 0.1  # forces are not trivially zero
    assert np.abs(f.sum(axis=0)).max() < 1e-13 * np.abs(f).sum()


# (d) energy --------------------------------------------------------------------------


@pytest.mark.parametrize(
    "params",
    [(A1, B1, A2, B2), (0.5, 0.5, 0.3, 2.5), (0.7, 3.0, 0.2, 1.0)],
    ids=["b12", "pow", "ln-repulsive"],
)
def test_force_is_minus_energy_gradient(params):
    a1, b1, a2, b2 = params
    pos = random_positions(6, 4, scale=1.5)
    h = 1e-6
    grad = np.zeros_like(pos)
    for i in range(pos.shape[0]):
        for c in range(3):
            plus, minus = pos.copy(), pos.copy()
            plus[i, c] += h
            minus[i, c] -= h
            grad[i, c] = (energy(plus, a1, b1, a2, b2) - energy(minus, a1, b1, a2, b2)) / (2 * h)
    f = forces_general(pos, a1, b1, a2, b2)
    np.testing.assert_allclose(-grad, f, rtol=1e-6, atol=1e-8 * np.abs(f).max())
    if (b1, b2) == (1.0, 2.0):
        np.testing.assert_allclose(-grad, forces_b12(pos, a1, a2), rtol=1e-6, atol=1e-8 * np.abs(f).max())


def test_energy_of_one_pair_by_hand():
    # d = 2: U = 0.5 ln 2 - 0.25 * d^-1 / (-1) = 0.5 ln 2 + 0.125
    pos = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 2.0]])
    assert energy(pos) == pytest.approx(0.5 * math.log(2.0) + 0.125, rel=1e-14)


def test_pair_force_zero_at_equilibrium_distance():
    d0 = A2 / A1  # 0.5: alpha1/d = alpha2/d^2
    for forces in (forces_b12, forces_general):
        f = forces(np.array([[0.0, 0.0, 0.0], [d0, 0.0, 0.0]]))
        assert np.abs(f).max() < 1e-14
        inside = forces(np.array([[0.0, 0.0, 0.0], [0.8 * d0, 0.0, 0.0]]))
        outside = forces(np.array([[0.0, 0.0, 0.0], [1.2 * d0, 0.0, 0.0]]))
        assert inside[0, 0] < 0 < inside[1, 0]  # repelled
        assert outside[0, 0] > 0 > outside[1, 0]  # pulled together
    u = [energy(np.array([[0.0, 0.0, 0.0], [d, 0.0, 0.0]])) for d in (0.49, 0.5, 0.51)]
    assert u[1] < u[0] and u[1] < u[2]  # minimum of the pair potential


# (e) augmentation ------------------------------------------------------------------


def augment(pos, radius, alpha_a, beta_a, delta_a):
    f = [np.zeros(len(pos)) for _ in range(3)]
    near_field_augment(*split(pos), np.asarray(radius, dtype=float), alpha_a, beta_a, delta_a, *f)
    return np.stack(f, axis=1)


def test_augmentation_only_within_contact_range():
    radius = [0.3, 0.2]  # (a_i + a_j) delta_a = 0.5 * 1.5 = 0.75
    near = np.array([[0.0, 0.0, 0.0], [0.0, 0.7, 0.0]])
    far = np.array([[0.0, 0.0, 0.0], [0.0, 0.8, 0.0]])
    f = augment(near, radius, 2.0, -3.0, 1.5)
    expected = 2.0 * 0.7**-3.0  # alpha_a d^beta_a along n_01 = +y
    np.testing.assert_allclose(f, [[0, expected, 0], [0, -expected, 0]], rtol=1e-13, atol=1e-13)
    assert np.all(augment(far, radius, 2.0, -3.0, 1.5) == 0.0)
    # the range scales with delta_a: at delta_a = 1.7 (range 0.85) d = 0.8 is inside
    assert augment(far, radius, 2.0, -3.0, 1.7)[0, 1] == pytest.approx(2.0 * 0.8**-3.0, rel=1e-13)


def test_augmentation_boundary_inclusive_and_pairwise():
    radius = [0.25, 0.25, 0.25]  # range (0.25 + 0.25) * 1.0 = 0.5, exact in binary
    pos = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [0.0, 0.0, 3.0]])  # only pair 0-1 at d = 0.5
    f = augment(pos, radius, 1.5, 1.0, 1.0)
    expected = 1.5 * 0.5  # alpha_a d^beta_a
    np.testing.assert_allclose(f, [[expected, 0, 0], [-expected, 0, 0], [0, 0, 0]], rtol=1e-14, atol=1e-15)
    f0 = np.full((3, 3), 7.0)
    fx, fy, fz = (f0[:, k].copy() for k in range(3))
    near_field_augment(*split(pos), np.asarray(radius), 1.5, 1.0, 1.0, fx, fy, fz)
    np.testing.assert_allclose(np.stack([fx, fy, fz], 1), f0 + f, atol=1e-14)  # adds, does not zero


# on-disk cache: a second process compiles nothing -----------------------------------

_CACHE_PROBE = """
import numpy as np
from solver.kernels import near_field as nf
x = np.array([0.0, 1.0, 0.0]); y = np.array([0.0, 0.0, 2.0]); z = np.zeros(3)
f = [np.zeros(3) for _ in range(3)]
nf.near_field_b12(x, y, z, 0.5, 0.25, *f)
nf.near_field_general(x, y, z, 0.5, 1.0, 0.25, 2.0, *f)
nf.near_field_energy(x, y, z, 0.5, 1.0, 0.25, 2.0)
nf.near_field_augment(x, y, z, np.ones(3), 1.0, 1.0, 1.0, *f)
print(sum(k.stats.cache_misses.get(k.signatures[0], 0) for k in
      (nf.near_field_b12, nf.near_field_general, nf.near_field_energy, nf.near_field_augment)))
"""


@pytest.mark.skipif(os.environ.get("SOLVER_NO_JIT_CACHE", "") != "", reason="JIT cache disabled")
def test_second_process_hits_disk_cache():
    root = Path(__file__).resolve().parents[1]
    env = dict(os.environ, PYTHONPATH=str(root) + os.pathsep + os.environ.get("PYTHONPATH", ""))

    def probe():
        out = subprocess.run(
            [sys.executable, "-c", _CACHE_PROBE],
            cwd=root,
            env=env,
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert out.returncode == 0, out.stderr
        return int(out.stdout.strip().splitlines()[-1])

    probe()  # fills the cache if needed
    assert probe() == 0
