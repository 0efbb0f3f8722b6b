"""Pointwise laws, per-particle body kernels, figures of merit and closed forms.

Every expected number is derived by hand in the comment next to it (docs/model.md sections
2, 3, 6, 8 and 9); none is computed by the code under test.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from solver import exact
from solver.fom import deposited_mask, figures_of_merit
from solver.kernels import body
from solver.laws.contact import (
    bounce_speed,
    load_carrying_impulse,
    paper_normal_impulse,
    restitution,
    stick_or_slip,
)
from solver.laws.lorentz import in_field_region, lorentz_force
from solver.laws.near_field import (
    pair_force,
    pair_potential,
    spring_force,
    spring_potential,
    term_potential,
)
from solver.laws.wall import penalty_energy, penalty_force, penetration

A1, B1, A2, B2 = 0.5, 1.0, 0.25, 2.0
REL = 1e-12


def central_difference(f, x, h):
    return (f(x + h) - f(x - h)) / (2.0 * h)


# ----------------------------------------------------------------------------- near field


@pytest.mark.parametrize(
    "d, expected",
    [
        (0.5, 0.0),  # 0.5/0.5 - 0.25/0.25 = 1 - 1 = 0 (the force-free distance alpha2/alpha1)
        (0.1, -20.0),  # 0.5/0.1 - 0.25/0.01 = 5 - 25 = -20 (repels)
        (0.25, -2.0),  # 0.5/0.25 - 0.25/0.0625 = 2 - 4 = -2
        (1.0, 0.25),  # 0.5 - 0.25 = 0.25 (attracts)
        (2.0, 0.1875),  # 0.25 - 0.0625 = 0.1875
    ],
)
def test_pair_force_reference_law(d, expected):
    assert pair_force(d, A1, B1, A2, B2) == pytest.approx(expected, rel=REL, abs=1e-13)


def test_pair_force_general_exponents():
    # alpha1 = 2, beta1 = 3, alpha2 = 1, beta2 = 0.5 at d = 4: 2/64 - 1/2 = 0.03125 - 0.5 = -0.46875
    assert pair_force(4.0, 2.0, 3.0, 1.0, 0.5) == pytest.approx(-0.46875, rel=REL)


def test_pair_potential_hand_values():
    # U = 0.5 ln d - 0.25 d^(-1)/(-1) = 0.5 ln d + 0.25/d
    # d = 1: 0 + 0.25 = 0.25
    assert pair_potential(1.0, A1, B1, A2, B2) == pytest.approx(0.25, rel=REL)
    # d = 0.5: 0.5 ln 0.5 + 0.5 = 0.5 - 0.5 ln 2 = 0.15342640972002736
    assert pair_potential(0.5, A1, B1, A2, B2) == pytest.approx(0.5 - 0.5 * math.log(2.0), rel=REL)
    # a pulling term 2 d^-3 stores 2 d^-2/(-2) = -d^-2: -0.25 at d = 2
    assert term_potential(2.0, 2.0, 3.0) == pytest.approx(-0.25, rel=REL)
    # beta = 1: alpha ln d, 3 ln e = 3 at d = e
    assert term_potential(math.e, 3.0, 1.0) == pytest.approx(3.0, rel=REL)


@pytest.mark.parametrize("params", [(A1, B1, A2, B2), (2.0, 3.0, 1.0, 0.5), (0.3, 2.5, 0.7, 1.0)])
@pytest.mark.parametrize("d", [0.1, 0.37, 0.5, 1.3, 4.0])
def test_pair_potential_derivative_is_force(params, d):
    # dU/dd = alpha1 d^-beta1 - alpha2 d^-beta2 (docs/model.md §9)
    h = 1e-5 * d
    dudd = central_difference(lambda x: pair_potential(x, *params), d, h)
    f = pair_force(d, *params)
    assert dudd == pytest.approx(f, rel=1e-7, abs=1e-7 * abs(params[0] * d ** -params[1]))


def test_spring_force_and_potential():
    # k = 3, L0 = 2: stretched to 2.5 -> 3 * 0.5 = 1.5 (pulls i towards j), U = 3 * 0.25 / 2 = 0.375
    assert spring_force(2.5, 3.0, 2.0) == pytest.approx(1.5, rel=REL)
    assert spring_potential(2.5, 3.0, 2.0) == pytest.approx(0.375, rel=REL)
    # compressed to 1.6 -> 3 * (-0.4) = -1.2 (pushes apart), U = 3 * 0.16 / 2 = 0.24
    assert spring_force(1.6, 3.0, 2.0) == pytest.approx(-1.2, rel=REL)
    assert spring_potential(1.6, 3.0, 2.0) == pytest.approx(0.24, rel=REL)
    assert spring_force(2.0, 3.0, 2.0) == 0.0
    for d in (1.1, 2.7):
        dudd = central_difference(lambda x: spring_potential(x, 3.0, 2.0), d, 1e-6)
        assert dudd == pytest.approx(spring_force(d, 3.0, 2.0), rel=1e-8)


# ----------------------------------------------------------------------------- Lorentz


def test_lorentz_force_hand_case():
    # q = 2, E = (1, 2, 3), v = (4, 5, 6), B = (7, 8, 9):
    # v x B = (5*9 - 6*8, 6*7 - 4*9, 4*8 - 5*7) = (-3, 6, -3)
    # F = 2 ((1, 2, 3) + (-3, 6, -3)) = 2 (-2, 8, 0) = (-4, 16, 0)
    f = lorentz_force(2.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0)
    assert f == pytest.approx((-4.0, 16.0, 0.0), rel=REL, abs=1e-12)


@pytest.mark.parametrize(
    "v, b",
    [
        ((4.0, 5.0, 6.0), (7.0, 8.0, 9.0)),
        ((-1.0, 0.3, 2.0), (0.0, 0.0, 100.0)),
        ((50.0, 0.0, 0.0), (0.0, 100.0, 0.0)),
    ],
)
def test_lorentz_magnetic_part_does_no_work(v, b):
    # E = 0: F = q v x B is perpendicular to v, F . v = 0 to round-off
    f = lorentz_force(-1.5, 0.0, 0.0, 0.0, *v, *b)
    scale = 1.5 * np.linalg.norm(v) ** 2 * np.linalg.norm(b)
    assert abs(np.dot(f, v)) <= 1e-14 * scale
    assert np.linalg.norm(f) > 0.0


def test_in_field_region_edge():
    # the region is x >= x_from (closed at the edge)
    assert in_field_region(5.0, 5.0) == 1.0
    assert in_field_region(4.999, 5.0) == 0.0
    assert in_field_region(7.0, 5.0) == 1.0


def test_electric_force_with_region_mask_adds():
    # x = 4, 5, 6 with the region x >= 5: mask (0, 1, 1); q = (1, 2, 3), E = (10, 0, 1)
    # F starts at 1 everywhere and is ADDED to: x row 1 + (0, 20, 30), y row 1, z row 1 + (0, 2, 3)
    R = np.array([[4.0, 5.0, 6.0], [0.0, 1.0, 2.0], [0.0, 0.0, 0.0]])
    mask = np.full(3, -7.0)
    body.field_mask(R, 5.0, mask)
    np.testing.assert_array_equal(mask, [0.0, 1.0, 1.0])
    charge = np.array([1.0, 2.0, 3.0])
    F = np.ones((3, 3))
    body.electric_force(charge, mask, 10.0, 0.0, 1.0, F)
    np.testing.assert_allclose(F, [[1.0, 21.0, 31.0], [1.0, 1.0, 1.0], [1.0, 3.0, 4.0]], rtol=REL)


def test_magnetic_force_on_columns():
    # particle 0: q = 2, v = (4, 5, 6), B = (7, 8, 9): q v x B = 2 (-3, 6, -3) = (-6, 12, -6)
    # particle 1: q = -1, v = (1, 0, 0): v x B = (0*9 - 0*8, 0*7 - 1*9, 1*8 - 0*7) = (0, -9, 8) -> (0, 9, -8)
    V = np.array([[4.0, 1.0], [5.0, 0.0], [6.0, 0.0]])
    charge = np.array([2.0, -1.0])
    F = np.zeros((3, 2))
    body.magnetic_force(charge, V, 7.0, 8.0, 9.0, F)
    np.testing.assert_allclose(F, [[-6.0, 0.0], [12.0, 9.0], [-6.0, -8.0]], rtol=REL, atol=1e-12)
    # and it does no work on either particle
    assert np.abs((F * V).sum(axis=0)).max() <= 1e-12


# ----------------------------------------------------------------------------- wall


def test_penetration_sign_convention():
    # facing -1: domain x < wall.x; depth = x + a - wall.x
    assert penetration(5.96, 0.05, 6.0, -1.0) == pytest.approx(0.01, rel=1e-9)  # 6.01 - 6
    assert penetration(5.90, 0.05, 6.0, -1.0) == pytest.approx(-0.05, rel=1e-9)  # gap 0.05
    assert penetration(5.95, 0.05, 6.0, -1.0) == pytest.approx(0.0, abs=1e-15)  # touching
    # facing +1: domain x > wall.x; depth = wall.x - (x - a)
    assert penetration(0.03, 0.05, 0.0, 1.0) == pytest.approx(0.02, rel=1e-9)  # 0 - (0.03 - 0.05)
    assert penetration(0.25, 0.05, 0.0, 1.0) == pytest.approx(-0.2, rel=1e-9)  # gap 0.2


def test_penalty_force_and_energy():
    # K = 1e4, beta = 2: delta = 0.01 -> 1e4 * 1e-4 = 1; delta = 0.07 -> 1e4 * 0.0049 = 49
    assert penalty_force(0.01, 1e4, 2.0) == pytest.approx(1.0, rel=REL)
    assert penalty_force(0.07, 1e4, 2.0) == pytest.approx(49.0, rel=REL)
    # beta = 1.5: 1e4 * 0.04^1.5 = 1e4 * 0.008 = 80
    assert penalty_force(0.04, 1e4, 1.5) == pytest.approx(80.0, rel=1e-10)
    # zero outside (gap) and at contact
    assert penalty_force(-0.3, 1e4, 2.0) == 0.0
    assert penalty_force(0.0, 1e4, 2.0) == 0.0
    assert penalty_energy(-0.3, 1e4, 2.0) == 0.0
    # stored energy K delta^3/3: 1e4 * 1e-6 / 3 = 1/300
    assert penalty_energy(0.01, 1e4, 2.0) == pytest.approx(1.0 / 300.0, rel=REL)
    for depth in (0.003, 0.02, 0.07):
        for beta in (1.0, 1.5, 2.0, 3.0):
            dedd = central_difference(lambda x, b=beta: penalty_energy(x, 1e4, b), depth, 1e-7)
            assert dedd == pytest.approx(penalty_force(depth, 1e4, beta), rel=1e-6)


def test_wall_penalty_pushes_along_facing():
    # facing -1, wall at 6, a = 0.05, K = 1e4, beta = 2:
    # x = 5.9 (gap 0.05): 0;  x = 5.96 (depth 0.01): -1;  x = 6.02 (depth 0.07): -49
    R = np.array([[5.9, 5.96, 6.02], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    radius = np.full(3, 0.05)
    F = np.zeros((3, 3))
    body.wall_penalty(R, radius, 6.0, -1.0, 1e4, 2.0, F)
    np.testing.assert_allclose(F[0], [0.0, -1.0, -49.0], rtol=1e-9, atol=1e-12)
    assert not F[1:].any()
    # facing +1, wall at 0: x = 0.03 (depth 0.02): +1e4 * 4e-4 = +4 (back into x > 0)
    R = np.array([[0.03, 0.5], [0.0, 0.0], [0.0, 0.0]])
    F = np.zeros((3, 2))
    body.wall_penalty(R, np.full(2, 0.05), 0.0, 1.0, 1e4, 2.0, F)
    np.testing.assert_allclose(F[0], [4.0, 0.0], rtol=1e-9, atol=1e-12)


# ----------------------------------------------------------------------------- contact laws


def test_restitution_velocity_law():
    # e0 = 0.5, e_min = 0.2, v_star = 10
    # dv = 2: 0.5 (1 - 2/10) = 0.4; the sign of dv does not matter
    assert restitution(2.0, 0.5, 0.2, 10.0) == pytest.approx(0.4, rel=REL)
    assert restitution(-2.0, 0.5, 0.2, 10.0) == pytest.approx(0.4, rel=REL)
    # dv = 0: e0
    assert restitution(0.0, 0.5, 0.2, 10.0) == pytest.approx(0.5, rel=REL)
    # dv = 5: 0.5 * 0.5 = 0.25 (still above e_min)
    assert restitution(5.0, 0.5, 0.2, 10.0) == pytest.approx(0.25, rel=REL)
    # above 10 (1 - 0.2/0.5) = 6 m/s: e_min
    for dv in (6.5, 7.0, 50.0, 150.0):
        assert restitution(dv, 0.5, 0.2, 10.0) == pytest.approx(0.2, rel=REL)


def test_restitution_constant_form():
    # v_star = inf: dv/v_star = 0, e = e0 at any speed
    for dv in (0.0, 1.0, 50.0, 1e6):
        assert restitution(dv, 0.3, 0.0, math.inf) == pytest.approx(0.3, rel=REL)


def test_paper_normal_impulse_matches_model_formula():
    # Hand case, n from i to j: m_i = 1, m_j = 3, u_i = 2, u_j = -1 (closing c = u_i - u_j = 3),
    # Ebar_in = 4 (pushes i towards j), Ebar_jn = -6 (pushes j towards i), delta_t = 0.01, e = 0.5.
    # docs/model.md §3: u_i' = (m_i u_i + m_j (u_j - e (u_i - u_j)) + (Ebar_in + Ebar_jn) dt) / (m_i + m_j)
    #                  = (2 + 3 (-1 - 1.5) + (-2) 0.01) / 4 = (2 - 7.5 - 0.02) / 4 = -1.38
    #   J_n = m_i (u_i' - u_i) - Ebar_in dt = (-1.38 - 2) - 0.04 = -3.42   (along n, on i)
    # The law's conventions: A = Ebar_in/m_i - Ebar_jn/m_j = 4 + 2 = 6, mu_red = 3/4, P = -J_n = 3.42
    # (by hand: 0.75 ((1 + 0.5) 3 + 6 * 0.01) = 0.75 * 4.56 = 3.42).
    p = paper_normal_impulse(3.0, 6.0, 0.75, 0.5, 0.01)
    assert -p == pytest.approx(-3.42, rel=1e-12)
    # Applying -P on i and +P on j together with the smooth forces over dt:
    #   u_i' = 2 + (-3.42 + 0.04)/1 = -1.38 (the formula above);
    #   u_j' = -1 + (3.42 - 0.06)/3 = 0.12, so u_j' - u_i' = 1.5 = -e (u_j - u_i) = -0.5 (-3)
    #   and momentum -1.38 + 0.36 = -1.02 = (2 - 3) + (4 - 6) 0.01.
    ui_new = 2.0 + (-p + 4.0 * 0.01) / 1.0
    uj_new = -1.0 + (p - 6.0 * 0.01) / 3.0
    assert ui_new == pytest.approx(-1.38, rel=1e-12)
    assert uj_new == pytest.approx(0.12, rel=1e-12)
    assert uj_new - ui_new == pytest.approx(1.5, rel=1e-12)
    # no smooth forces: textbook u_j' - u_i' = -e (u_j - u_i) = 1.5
    p0 = paper_normal_impulse(3.0, 0.0, 0.75, 0.5, 0.01)
    assert (-1.0 + p0 / 3.0) - (2.0 - p0) == pytest.approx(1.5, rel=1e-12)


def test_paper_normal_impulse_wall():
    # the wall: mu_red = m_i = 2, u_i = 3 into it (c = 3), e = 0.2, Ebar_in = 5 (pushing in), dt = 0.01
    # J_n = -m_i (1 + e) u_i - Ebar_in dt = -2 * 1.2 * 3 - 0.05 = -7.25; P = 7.25
    # A = Ebar_in/m_i = 2.5: 2 (1.2 * 3 + 2.5 * 0.01) = 7.2 + 0.05 = 7.25
    assert paper_normal_impulse(3.0, 2.5, 2.0, 0.2, 0.01) == pytest.approx(7.25, rel=1e-12)


def test_load_carrying_impulse_both_branches():
    mu, e, dt, dtc = 0.75, 0.5, 0.01, 1e-4
    # rebound outlasts the push: e c = 1.5 > A (dt - dtc) = 6 * 0.0099 = 0.0594
    # P = 0.75 (3 + 0.06 + 1.5 - 0.0594) = 0.75 * 4.5006 = 3.37545 = paper impulse 0.75 (4.5 + 6e-4)
    assert load_carrying_impulse(3.0, 6.0, mu, e, dt, dtc) == pytest.approx(3.37545, rel=1e-12)
    assert load_carrying_impulse(3.0, 6.0, mu, e, dt, dtc) == pytest.approx(
        paper_normal_impulse(3.0, 6.0, mu, e, dtc), rel=1e-12
    )
    # resting contact (c = 0): carries the push over the whole step, mu A dt = 0.75 * 0.06 = 0.045
    # (the paper's impulse would carry only mu A dtc = 4.5e-4)
    assert load_carrying_impulse(0.0, 6.0, mu, e, dt, dtc) == pytest.approx(0.045, rel=1e-12)
    # slow impact that the push outlasts: c = 0.01, e c = 0.005 < 0.0594: 0.75 (0.01 + 0.06) = 0.0525
    assert load_carrying_impulse(0.01, 6.0, mu, e, dt, dtc) == pytest.approx(0.0525, rel=1e-12)
    # separating with no push: 0.75 (-1 + 0 + max(0, -0.5)) < 0 -> clipped to 0 (never attractive)
    assert load_carrying_impulse(-1.0, 0.0, mu, e, dt, dtc) == 0.0
    # pulled apart at rest: 0.75 (0 - 0.06 + max(0, 0 + 0.0594)) = 0.75 (-6e-4) < 0 -> 0
    assert load_carrying_impulse(0.0, -6.0, mu, e, dt, dtc) == 0.0


def test_bounce_speed():
    # e c - max(A, 0) (dt - dtc): 0.5 * 3 - 6 * 0.0099 = 1.5 - 0.0594 = 1.4406
    assert bounce_speed(3.0, 6.0, 0.5, 0.01, 1e-4) == pytest.approx(1.4406, rel=1e-12)
    # the push eats the rebound: 0.005 - 0.0594 < 0 -> 0
    assert bounce_speed(0.01, 6.0, 0.5, 0.01, 1e-4) == 0.0
    # a pull (A < 0) does not add to the bounce: 1.5
    assert bounce_speed(3.0, -6.0, 0.5, 0.01, 1e-4) == pytest.approx(1.5, rel=1e-12)


def test_stick_or_slip():
    mu_s, mu_d, jn = 0.2, 0.1, -10.0  # |jn| = 10: static limit 2, kinetic 1
    # a new (not sliding) contact sticks below mu_s |jn| = 2 and returns J_stick
    assert stick_or_slip(1.5, jn, mu_s, mu_d, False) == pytest.approx(1.5, rel=REL)
    assert stick_or_slip(-1.5, jn, mu_s, mu_d, False) == pytest.approx(-1.5, rel=REL)
    assert stick_or_slip(2.0, jn, mu_s, mu_d, False) == pytest.approx(2.0, rel=REL)  # on the cone
    # above mu_s |jn| it slips with mu_d |jn| = 1 along J_stick
    assert stick_or_slip(3.0, jn, mu_s, mu_d, False) == pytest.approx(1.0, rel=REL)
    assert stick_or_slip(-3.0, jn, mu_s, mu_d, False) == pytest.approx(-1.0, rel=REL)
    # already sliding: tested against mu_d |jn| = 1, so 1.5 keeps slipping at 1 (kinetic until it stops)
    assert stick_or_slip(1.5, jn, mu_s, mu_d, True) == pytest.approx(1.0, rel=REL)
    assert stick_or_slip(-1.5, jn, mu_s, mu_d, True) == pytest.approx(-1.0, rel=REL)
    # ... and stops (sticks) once J_stick <= mu_d |jn|
    assert stick_or_slip(0.8, jn, mu_s, mu_d, True) == pytest.approx(0.8, rel=REL)


# ----------------------------------------------------------------------------- figures of merit


def test_figures_of_merit_hand_layout():
    # four particles that remain (a fifth was removed), d_tar = 1:
    #   (5.9, 0, 0) d = 0;  (5.9, 0.3, 0.4) d = 0.5;  (5.7, 1.2, 0.5) d = 1.3;  (5.5, 0, 3) d = 3
    pos = np.array([[5.9, 0.0, 0.0], [5.9, 0.3, 0.4], [5.7, 1.2, 0.5], [5.5, 0.0, 3.0]])
    fom = figures_of_merit(pos, np.ones(4), 1.0, 5, 1)
    # two with d <= 1 over the initial N = 5: 0.4 (not 2/4)
    assert fom["deposition_fraction"] == pytest.approx(0.4, rel=REL)
    assert fom["count"] == 4 and fom["removed"] == 1
    # mean x = 23/4 = 5.75; deviations 0.15, 0.15, -0.05, -0.25, squares sum 0.11 -> var 0.11/4 = 0.0275
    assert fom["mean_x"] == pytest.approx(5.75, rel=REL)
    assert fom["var_x"] == pytest.approx(0.0275, rel=1e-10)
    assert fom["std_x"] == pytest.approx(math.sqrt(0.0275), rel=1e-10)
    # mean d = 4.8/4 = 1.2; deviations -1.2, -0.7, 0.1, 1.8, squares sum 5.18 -> var 1.295 (1/n, not 1/(n-1))
    assert fom["mean_d"] == pytest.approx(1.2, rel=1e-12)
    assert fom["var_d"] == pytest.approx(1.295, rel=1e-10)
    assert fom["std_d"] == pytest.approx(math.sqrt(1.295), rel=1e-10)


def test_figures_of_merit_mass_weighted_moments():
    # two particles, masses 1 and 3, at x = 0 and 4 (y = z = 0): weights 1/4, 3/4,
    # weighted mean 3, deviations -3, 1: var_w = 9/4 + 3/4 = 3,
    # third moment -27/4 + 3/4 = -6 -> skew -6 / 3^1.5 = -2/sqrt(3); fourth 81/4 + 3/4 = 21 -> kurt 21/9 = 7/3
    # (var_x itself is the unweighted 1/n variance: deviations +-2 -> 4)
    pos = np.array([[0.0, 0.0, 0.0], [4.0, 0.0, 0.0]])
    fom = figures_of_merit(pos, np.array([1.0, 3.0]), 1.0, 2, 0)
    assert fom["skew_x"] == pytest.approx(-2.0 / math.sqrt(3.0), rel=1e-10)
    assert fom["kurt_x"] == pytest.approx(7.0 / 3.0, rel=1e-10)
    assert fom["var_x"] == pytest.approx(4.0, rel=1e-12)
    assert fom["deposition_fraction"] == pytest.approx(1.0)


def test_figures_of_merit_empty_population():
    fom = figures_of_merit(np.zeros((0, 3)), np.zeros(0), 1.0, 10, 3)
    assert fom["count"] == 0 and fom["removed"] == 3 and fom["deposition_fraction"] == 0.0
    assert math.isnan(fom["mean_x"])


def test_deposited_mask_within_skin():
    # wall at 6 facing -1, a = 0.05, skin 1e-3 a = 5e-5: gap = 6 - x - 0.05
    #   x = 5.95 gap 0 -> yes; 5.94996 gap 4e-5 -> yes; 5.9499 gap 1e-4 -> no;
    #   5.96 gap -0.01 (penetrating) -> yes; 5.5 -> no
    pos = np.zeros((5, 3))
    pos[:, 0] = [5.95, 5.94996, 5.9499, 5.96, 5.5]
    mask = deposited_mask(pos, np.full(5, 0.05), 6.0, -1, 1e-3)
    np.testing.assert_array_equal(mask, [True, True, False, True, False])
    # facing +1, wall at 0: gap = x - a: x = 0.05 yes, 0.05004 yes, 0.0502 no
    pos = np.zeros((3, 3))
    pos[:, 0] = [0.05, 0.05004, 0.0502]
    mask = deposited_mask(pos, np.full(3, 0.05), 0.0, 1, 1e-3)
    np.testing.assert_array_equal(mask, [True, True, False])


# ----------------------------------------------------------------------------- exact solutions


def test_head_on_identities():
    # m_i = 1, m_j = 3, u_i = 2, u_j = -1, e = 0.5:
    # u_i' = (2 - 3 - 3 * 0.5 * 3)/4 = -5.5/4 = -1.375; u_j' = (2 - 3 + 1 * 0.5 * 3)/4 = 0.125
    # momentum: -1.375 + 0.375 = -1 = 2 - 3; u_j' - u_i' = 1.5 = -0.5 (-1 - 2)
    # KE before 0.5*4 + 0.5*3*1 = 3.5; after 0.5*1.890625 + 0.5*3*0.015625 = 0.96875: loss 2.53125
    # = (1 - 0.25) * (3/4) * 9 / 2
    out = exact.head_on(1.0, 3.0, 2.0, -1.0, 0.5)
    assert out["u_i"] == pytest.approx(-1.375, rel=REL)
    assert out["u_j"] == pytest.approx(0.125, rel=REL)
    assert out["energy_loss"] == pytest.approx(2.53125, rel=REL)
    assert 1.0 * out["u_i"] + 3.0 * out["u_j"] == pytest.approx(-1.0, rel=REL)
    ke1 = 0.5 * out["u_i"] ** 2 + 1.5 * out["u_j"] ** 2
    assert 3.5 - ke1 == pytest.approx(out["energy_loss"], rel=REL)
    # e = 1: elastic, no loss, equal masses exchange velocities
    el = exact.head_on(2.0, 2.0, 1.0, -1.0, 1.0)
    assert el["u_i"] == pytest.approx(-1.0) and el["u_j"] == pytest.approx(1.0)
    assert el["energy_loss"] == pytest.approx(0.0, abs=1e-15)


def test_exact_restitution_duplicate():
    assert exact.restitution(2.0, 0.5, 0.2, 10.0) == pytest.approx(0.4, rel=REL)
    assert exact.restitution(50.0, 0.5, 0.2, 10.0) == pytest.approx(0.2, rel=REL)


GYRATION_CASES = [
    # (r0, v0, q, m, E, B)
    ((0.1, 0.2, 0.3), (1.0, -2.0, 0.5), 1.5, 0.5, (3.0, -1.0, 2.0), (1.0, 2.0, 2.0)),
    ((0.0, 0.0, 0.0), (5.0, 0.0, 0.0), 1.0, 1.0471975511965976, (100.0, 0.0, 30.0), (0.0, 0.0, 100.0)),
    ((1.0, -1.0, 0.0), (0.0, 3.0, -1.0), -2.0, 0.7, (0.0, 4.0, 1.0), (0.5, 0.0, -1.5)),  # q < 0
]


@pytest.mark.parametrize("r0, v0, q, m, E, B", GYRATION_CASES)
def test_gyration_satisfies_equation_of_motion(r0, v0, q, m, E, B):
    omega = abs(q) * np.linalg.norm(B) / m
    t = np.linspace(0.0, 3.0 * 2.0 * math.pi / omega, 23)[1:]
    h = 1e-5 / omega
    r, v = exact.gyration(t, r0, v0, q, m, E, B)
    rp, vp = exact.gyration(t + h, r0, v0, q, m, E, B)
    rm, vm = exact.gyration(t - h, r0, v0, q, m, E, B)
    dvdt = (vp - vm) / (2.0 * h)
    drdt = (rp - rm) / (2.0 * h)
    rhs = q * (np.asarray(E) + np.cross(v, np.asarray(B))) / m  # m dv/dt = q (E + v x B)
    scale = np.abs(rhs).max() + 1e-300
    np.testing.assert_allclose(dvdt, rhs, rtol=0, atol=1e-6 * scale)
    np.testing.assert_allclose(drdt, v, rtol=0, atol=1e-6 * np.abs(v).max())
    r_0, v_0 = exact.gyration(0.0, r0, v0, q, m, E, B)
    np.testing.assert_allclose(r_0[0], r0, atol=1e-14)
    np.testing.assert_allclose(v_0[0], v0, atol=1e-13)


def test_gyration_hand_case():
    # q = m = 1, E = (4, 0, 0), B = (0, 0, 2), from rest at the origin: omega = 2,
    # v_d = E x B/|B|^2 = (0, -8, 0)/4 = (0, -2, 0), u0 = -v_d = (0, 2, 0), u0 x b = (2, 0, 0).
    # At t = pi/2 (half a turn): v = v_d - u0 = (0, -4, 0);
    # r = v_d t + (u0 x b)(1 - cos pi)/omega = (0, -pi, 0) + (2, 0, 0) = (2, -pi, 0).
    # (The x excursion 2 m E/(q B^2) = 2; initial acceleration +qE/m along x.)
    r, v = exact.gyration([math.pi / 2.0], (0, 0, 0), (0, 0, 0), 1.0, 1.0, (4, 0, 0), (0, 0, 2))
    np.testing.assert_allclose(r[0], [2.0, -math.pi, 0.0], atol=1e-12)
    np.testing.assert_allclose(v[0], [0.0, -4.0, 0.0], atol=1e-12)
    # E along b: q = 1, m = 2, E = (0, 0, 6), B = (0, 0, 2), v0 = (0, 0, 1): v_z = 1 + 3 t, z = t + 1.5 t^2
    # at t = 2: v_z = 7, z = 8
    r, v = exact.gyration([2.0], (0, 0, 0), (0, 0, 1), 1.0, 2.0, (0, 0, 6), (0, 0, 2))
    assert v[0, 2] == pytest.approx(7.0, rel=1e-12) and r[0, 2] == pytest.approx(8.0, rel=1e-12)
    # B = 0: uniform acceleration q E/m = (1, 0, 0); r = r0 + v0 t + t^2/2 at t = 2: (1 + 2 + 2, 0, 0)
    r, v = exact.gyration([2.0], (1, 0, 0), (1, 0, 0), 2.0, 4.0, (2, 0, 0), (0, 0, 0))
    np.testing.assert_allclose(r[0], [5.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(v[0], [3.0, 0.0, 0.0], atol=1e-12)


def test_sliding_formulas():
    # v0 = 5, m = 1, qE = 1000, mu_d = 0.1: deceleration 100, T = 5/100 = 0.05, s = 25/200 = 0.125
    out = exact.sliding(5.0, 1.0, 1000.0, 0.1)
    assert out["deceleration"] == pytest.approx(100.0, rel=REL)
    assert out["stop_time"] == pytest.approx(0.05, rel=REL)
    assert out["distance"] == pytest.approx(0.125, rel=REL)
    # s(0.02) = 5 * 0.02 - 100 * 0.0004/2 = 0.1 - 0.02 = 0.08; after the stop s stays 0.125
    s = exact.sliding_distance(np.array([0.0, 0.02, 0.05, 1.0]), 5.0, 1.0, 1000.0, 0.1)
    np.testing.assert_allclose(s, [0.0, 0.08, 0.125, 0.125], rtol=1e-12, atol=1e-15)


def test_spring_pair_formulas():
    # m = 2, k = 1: W = sqrt(2 k/m) = 1; qE = 10, mu_d = 0.1: c = mu_d qE/(2k) = 0.5
    # v0 = 0.5: tan(W T) = v0/(c W) = 1 -> T = pi/4;
    # u_max = -0.5 + sqrt(0.25 + 2 * 0.25/2) = -0.5 + sqrt(0.5); 2 k u_max = 0.414 < mu_s qE = 2: stays
    out = exact.spring_pair(0.5, 2.0, 1.0, 10.0, 0.1, 0.2)
    assert out["omega"] == pytest.approx(1.0, rel=REL)
    assert out["c"] == pytest.approx(0.5, rel=REL)
    assert out["stop_time"] == pytest.approx(math.pi / 4.0, rel=REL)
    assert out["u_max"] == pytest.approx(math.sqrt(0.5) - 0.5, rel=1e-12)
    assert out["comes_back"] is False
    # u(T) = -0.5 + 0.5 cos(pi/4) + 0.5 sin(pi/4) = -0.5 + sqrt(0.5) = u_max
    u = exact.spring_pair_u(np.array([0.0, math.pi / 4.0]), 0.5, 2.0, 1.0, 10.0, 0.1)
    np.testing.assert_allclose(u, [0.0, math.sqrt(0.5) - 0.5], atol=1e-14)
    # v0 = 2: u_max = -0.5 + sqrt(0.25 + 2 * 4/2) = sqrt(4.25) - 0.5 = 1.5616;
    # 2 k u_max = 3.12 > mu_s qE = 2: comes back
    out = exact.spring_pair(2.0, 2.0, 1.0, 10.0, 0.1, 0.2)
    assert out["u_max"] == pytest.approx(math.sqrt(4.25) - 0.5, rel=1e-12)
    assert out["stop_time"] == pytest.approx(math.atan(4.0), rel=1e-12)  # tan(T) = 2/0.5 = 4
    assert out["comes_back"] is True
    # no friction: quarter period, u_max = v0/W
    out = exact.spring_pair(2.0, 2.0, 1.0, 10.0, 0.0, 0.0)
    assert out["stop_time"] == pytest.approx(math.pi / 2.0, rel=1e-12)
    assert out["u_max"] == pytest.approx(2.0, rel=1e-12)
