"""Each pointwise law through the code path the solver runs.

The laws of ``solver/laws`` are plain Python; the kernels call their compiled form
(``solver.kernels.jit.law``). Here each kernel's result is compared with the plain law
evaluated by hand for the same particles, so a kernel that restated a formula (or
called another) would fail.
"""

import math

import numpy as np
import pytest

from solver.kernels import body, detection, friction, impulses
from solver.kernels import near_field as nf
from solver.kernels.jit import law
from solver.laws import contact, lorentz, near_field, wall

RNG = np.random.default_rng(7)


def test_compiled_laws_equal_plain_laws():
    cases = [
        (contact.restitution, (3.0, 0.5, 0.2, 10.0)),
        (contact.restitution, (30.0, 0.5, 0.2, 10.0)),
        (contact.bounce_speed, (5.0, 20.0, 0.4, 0.01, 1e-4)),
        (contact.paper_normal_impulse, (5.0, 20.0, 1.0, 0.4, 1e-4)),
        (contact.sticks, (0.3, 1.0, 0.2)),
        (contact.cone_limit, (3.0, 4.0, 0.0, 2.5)),
        (near_field.pair_coefficient_b12, (0.49, 0.5, 0.25)),
        (near_field.pair_coefficient, (0.49, 0.5, 1.5, 0.25, 2.5)),
        (near_field.augment_coefficient, (0.1, 2.0, 1.5)),
        (wall.wall_gap, (5.9, 0.05, 6.0, -1.0)),
        (wall.penetration, (5.96, 0.05, 6.0, -1.0)),
        (lorentz.magnetic_force, (1.0, 1.0, 2.0, 3.0, 0.0, 0.0, 100.0)),
    ]
    for f, args in cases:
        assert law(f)(*args) == pytest.approx(f(*args), rel=1e-15), f.__name__


def test_near_field_kernel_is_the_pair_law():
    # two particles at d = 0.8: F_0 = pair_force(d) n_01, F_1 = -F_0
    R = np.array([[0.0, 0.8], [0.0, 0.0], [0.0, 0.0]])
    for kernel in ("b12", "general"):
        F = np.zeros((3, 2))
        if kernel == "b12":
            nf.near_field_b12(R[0], R[1], R[2], 0.5, 0.25, F[0], F[1], F[2])
        else:
            nf.near_field_general(R[0], R[1], R[2], 0.5, 1.0, 0.25, 2.0, F[0], F[1], F[2])
        assert F[0, 0] == pytest.approx(near_field.pair_force(0.8, 0.5, 1.0, 0.25, 2.0), rel=1e-14)
        assert F[0, 1] == pytest.approx(-F[0, 0], rel=1e-15)
    energy = nf.near_field_energy(R[0], R[1], R[2], 0.5, 1.0, 0.25, 2.0)
    assert energy == pytest.approx(near_field.pair_potential(0.8, 0.5, 1.0, 0.25, 2.0), rel=1e-14)


def test_augmentation_kernel_force_and_energy_are_the_law():
    # alpha_a = 2, beta_a = 1.5, delta_a = 1.2, radii 0.05: range d_cut = 0.12; at d = 0.1
    # the pull is 2 * 0.1^1.5 and the energy 2 (0.1^2.5 - 0.12^2.5) / 2.5 (zero at d_cut)
    R = np.array([[0.0, 0.1], [0.0, 0.0], [0.0, 0.0]])
    radius = np.full(2, 0.05)
    F = np.zeros((3, 2))
    nf.near_field_augment(R[0], R[1], R[2], radius, 2.0, 1.5, 1.2, F[0], F[1], F[2])
    assert F[0, 0] == pytest.approx(2.0 * 0.1**1.5, rel=1e-14)
    e = nf.near_field_augment_energy(R[0], R[1], R[2], radius, 2.0, 1.5, 1.2)
    assert e == pytest.approx(2.0 * (0.1**2.5 - 0.12**2.5) / 2.5, rel=1e-14)
    # the force is minus the derivative of the stored energy in d (central difference)
    h = 1e-6
    ep = nf.near_field_augment_energy(np.array([0.0, 0.1 + h]), R[1], R[2], radius, 2.0, 1.5, 1.2)
    em = nf.near_field_augment_energy(np.array([0.0, 0.1 - h]), R[1], R[2], radius, 2.0, 1.5, 1.2)
    assert (ep - em) / (2 * h) == pytest.approx(F[0, 0], rel=1e-7)


def test_lorentz_kernels_are_the_law():
    n = 5
    charge = RNG.normal(size=n)
    V = RNG.normal(size=(3, n))
    mask = np.array([1.0, 0.0, 1.0, 1.0, 0.0])
    E, B = (10.0, -3.0, 2.0), (0.5, 1.0, -2.0)
    F = np.zeros((3, n))
    body.electric_force(charge, mask, *E, F)
    body.magnetic_force(charge, V, *B, F)
    for i in range(n):
        e = lorentz.electric_force(charge[i], mask[i], *E)
        m = lorentz.magnetic_force(charge[i], *V[:, i], *B)
        np.testing.assert_allclose(F[:, i], np.add(e, m), rtol=1e-14, atol=1e-15)
    R = np.array([[4.0, 5.0, 6.0, 5.0 - 1e-12, 7.0], np.zeros(n), np.zeros(n)])
    out = np.empty(n)
    body.field_mask(R, 5.0, out)
    assert out.tolist() == [lorentz.in_field_region(x, 5.0) for x in R[0]]
    total = body.electric_energy(R, charge, *E, 5.0)
    assert total == pytest.approx(
        sum(lorentz.electric_potential(charge[i], *R[:, i], *E, 5.0) for i in range(n))
    )


def test_wall_kernels_are_the_law():
    x = np.array([5.9, 5.96, 5.99, 6.02])
    R = np.vstack([x, np.zeros(4), np.zeros(4)])
    radius = np.full(4, 0.05)
    F = np.zeros((3, 4))
    body.wall_penalty(R, radius, 6.0, -1.0, 1e8, 2.0, F)
    for i in range(4):
        depth = wall.penetration(x[i], 0.05, 6.0, -1.0)
        assert F[0, i] == pytest.approx(-wall.penalty_force(depth, 1e8, 2.0), rel=1e-12)  # pow under fastmath
    gap = np.empty(4)
    nrm, closing, push, mu_red = np.empty((3, 4)), np.empty(4), np.empty(4), np.empty(4)
    ci, cj = np.arange(4), np.full(4, -1)
    detection.contact_geometry(
        ci,
        cj,
        R,
        np.zeros((3, 4)),
        np.zeros((3, 4)),
        radius,
        np.ones(4),
        6.0,
        -1.0,
        nrm,
        gap,
        closing,
        push,
        mu_red,
    )
    # fastmath may reassociate (6 - x) - a into 6 - (x + a): equal to round-off
    np.testing.assert_allclose(gap, [wall.wall_gap(xi, 0.05, 6.0, -1.0) for xi in x], rtol=0, atol=1e-15)


def test_contact_targets_use_the_restitution_and_bounce_laws():
    # a wall impact at 20 m/s with the reference law: e = e_min = 0.2; the target is minus
    # the bounce that survives a push of 100 m/s^2 over the rest of the step
    ci, cj = np.array([0]), np.array([-1])
    target, impact, e_used = np.empty(1), np.empty(1, np.bool_), np.empty(1)
    dt = 1e-3
    impulses.contact_targets(
        ci,
        cj,
        np.array([0.05]),
        np.array([0.0]),
        np.array([20.0]),
        np.array([100.0]),
        np.zeros(1),
        dt,
        0.01 * dt,
        1e-3,
        1e-3,
        0.2,
        0.5,
        0.2,
        10.0,
        target,
        impact,
        e_used,
    )
    e = contact.restitution(20.0, 0.5, 0.2, 10.0)
    assert e_used[0] == e == 0.2
    assert target[0] == pytest.approx(-contact.bounce_speed(20.0, 100.0, e, dt, 0.01 * dt), rel=1e-15)


def test_friction_kernel_uses_the_stick_test():
    # a new wall contact at rest pressed by A = 10 m/s^2 with a tangential push of 1.5 m/s^2:
    # J_stick = m 1.5 dt, P = m 10 dt: sticks for mu_s = 0.2 (1.5 <= 2), slides for mu_s = 0.1
    for mu_s, state in ((0.2, 0), (0.1, 1)):
        mu, out = np.empty(1), np.empty(1, np.int8)
        A = np.array([[10.0], [1.5], [0.0]])
        friction.friction_coefficients(
            np.array([0]),
            np.array([-1]),
            np.array([[1.0], [0.0], [0.0]]),
            np.zeros((3, 1)),
            A,
            np.array([1.0]),
            np.zeros(1),
            np.zeros(1),
            np.array([10.0]),
            np.zeros(1, np.bool_),
            np.full(1, -1, np.int8),
            np.array([0.05]),
            1e-3,
            1e-3,
            mu_s,
            0.05,
            mu,
            out,
        )
        assert out[0] == state == (0 if contact.sticks(1.5e-3, 10e-3, mu_s) else 1)
        assert mu[0] == (mu_s if state == 0 else 0.05)
    assert math.isclose(law(contact.cone_limit)(3.0, 4.0, 0.0, 2.5)[0], 1.5)
