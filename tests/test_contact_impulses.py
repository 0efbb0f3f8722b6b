"""Sequential impulses [docs/model.md §3, 4] on cases solved by hand.

Conventions (``solver/kernels/impulses.py``): contact k joins i = ci[k] and j = cj[k]
(j = -1: the wall), n_k points from i to j (into the wall), the closing speed is
c = (v_i - v_j) . n (> 0 approaching), a normal impulse P >= 0 acts as -P n on i and
+P n on j, the friction impulse T (tangent plane) as +T on i and -T on j.

``sequential_impulses`` is projected Gauss-Seidel: it converges to the impulses that
make every loaded contact close at exactly its target, with |T| <= mu P. Every case
below runs with relaxation 1, a generous pass cap and a tight tolerance, and must
report convergence. Expected numbers are derived in the docstrings, never computed
by the code under test.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from solver.kernels.detection import contact_geometry
from solver.kernels.impulses import apply_impulses, contact_targets, sequential_impulses

REL = 1e-12
X = np.array([1.0, 0.0, 0.0])


def solve(ci, cj, nrm, target, mu, inv_mass, U, pn=None, pt=None, max_passes=20_000, tolerance=1e-15):
    """Run the kernel from zero (or the given warm) impulses; U is updated in place."""
    m = len(ci)
    pn = np.zeros(m) if pn is None else pn
    pt = np.zeros((3, m)) if pt is None else pt
    passes, converged = sequential_impulses(
        np.asarray(ci, np.int64),
        np.asarray(cj, np.int64),
        np.ascontiguousarray(nrm, np.float64),
        np.asarray(target, np.float64),
        np.asarray(mu, np.float64),
        inv_mass,
        U,
        pn,
        pt,
        max_passes,
        tolerance,
        1.0,
        0.0,
    )
    assert converged, f"no convergence in {passes} passes"
    return pn, pt, passes


def closing_speeds(ci, cj, nrm, U):
    return np.array(
        [
            (U[:, i] - (U[:, j] if j >= 0 else 0.0)) @ nrm[:, k]
            for k, (i, j) in enumerate(zip(ci, cj, strict=True))
        ]
    )


# ---------------------------------------------------------------- (a) a stack on the wall


def stack(u0, u1, mass, tangential0=(0.0, 0.0), tangential1=(0.0, 0.0)):
    """Two spheres stacked along x on a wall below them (at smaller x).

    Particle 0 rests on the wall, particle 1 on particle 0. Contact 0: (0, wall),
    n = -x (from the particle into the wall); contact 1: (0, 1), n = +x (from 0 to 1).
    Velocities: v_0 = (-u0, t0), v_1 = (-u1, t1), i.e. both moving toward the wall.
    """
    ci = np.array([0, 0], np.int64)
    cj = np.array([-1, 1], np.int64)
    nrm = np.array([[-1.0, 1.0], [0.0, 0.0], [0.0, 0.0]])
    U = np.array([[-u0, -u1], [tangential0[0], tangential1[0]], [tangential0[1], tangential1[1]]])
    inv_mass = np.full(2, 1.0 / mass)
    return ci, cj, nrm, U, inv_mass


@pytest.mark.parametrize(
    "u0, u1, t_wall, t_pair",
    [
        (0.0, 1.0, 0.0, 0.0),  # upper sphere falls on a resting lower one
        (1.0, 1.0, 0.0, 0.0),  # both pressed by the same smooth push (v = -g dt)
        (0.3, 1.0, 0.1, -0.05),  # speculative wall target, separating bias in the pair
    ],
)
def test_stack_on_wall_normal_impulses(u0, u1, t_wall, t_pair):
    """Normal impulses of a two-sphere stack in closed form.

    Final velocities (along x) when both contacts are loaded and meet their targets:
      wall:  c_w = v_0' . (-x) = t_w           ->  v_0' = -t_w
      pair:  c_p = v_0' - v_1' = t_p           ->  v_1' = -t_w - t_p
    Momentum of each sphere (P_w acts as -P_w n_w = +P_w x on 0; P_p as -P_p x on 0 and
    +P_p x on 1):
      sphere 1:  m v_1' = -m u1 + P_p          ->  P_p = m (u1 - t_w - t_p)
      sphere 0:  m v_0' = -m u0 + P_w - P_p    ->  P_w = m (u0 - t_w) + P_p
    With targets 0: P_p = m u1, P_w = m (u0 + u1) (the wall carries both spheres).
    Cases: (0, 1): P_w = P_p = m; (1, 1): P_w = 2m, P_p = m;
    (0.3, 1, 0.1, -0.05): P_p = 0.95 m, P_w = 0.2 m + 0.95 m = 1.15 m.
    """
    m = 2.5
    ci, cj, nrm, U, inv_mass = stack(u0, u1, m)
    target = np.array([t_wall, t_pair])
    pn, pt, passes = solve(ci, cj, nrm, target, np.zeros(2), inv_mass, U)
    p_pair = m * (u1 - t_wall - t_pair)
    p_wall = m * (u0 - t_wall) + p_pair
    np.testing.assert_allclose(pn, [p_wall, p_pair], rtol=REL, atol=0)
    np.testing.assert_allclose(U[0], [-t_wall, -t_wall - t_pair], rtol=0, atol=REL)
    np.testing.assert_allclose(closing_speeds(ci, cj, nrm, U), target, rtol=0, atol=REL)
    assert np.all(U[1:] == 0.0) and np.all(pt == 0.0)  # mu = 0 and nothing tangential
    assert passes > 2  # Gauss-Seidel needs several passes here: each halves the error


def test_stack_single_pass_is_not_enough():
    # The check can fail: one pass (docs/model.md §3, failure 4) leaves the stack unconverged.
    # Pass 1 with u0 = 0, u1 = 1, targets 0: the wall contact is open (c_w = 0); the pair
    # closes at 1: P_p = m/2 gives v_0 = v_1 = -1/2, so the lower sphere now sinks into
    # the wall, with P_w = 0 != m.
    m = 2.5
    ci, cj, nrm, U, inv_mass = stack(0.0, 1.0, m)
    pn = np.zeros(2)
    pt = np.zeros((3, 2))
    passes, converged = sequential_impulses(
        ci, cj, nrm, np.zeros(2), np.zeros(2), inv_mass, U, pn, pt, 1, 1e-15, 1.0, 0.0
    )
    assert (passes, converged) == (1, False)
    np.testing.assert_allclose(pn, [0.0, 0.5 * m], rtol=REL)
    np.testing.assert_allclose(U[0], [-0.5, -0.5], rtol=REL)


def test_warm_start_converges_to_the_same_impulses():
    # Warm start (the caller applies the start impulses with apply_impulses first): half
    # and twice the exact impulses of the (1, 1) stack must both end at P_w = 2m, P_p = m.
    m = 2.5
    for scale in (0.5, 2.0):
        ci, cj, nrm, U, inv_mass = stack(1.0, 1.0, m)
        pn = scale * np.array([2.0 * m, m])
        pt = np.zeros((3, 2))
        apply_impulses(ci, cj, nrm, pn, pt, inv_mass, U)
        # apply_impulses by hand: v_0 = -1 + (2m - m) scale / m = -1 + scale, v_1 = -1 + scale
        np.testing.assert_allclose(U[0], [-1.0 + scale, -1.0 + scale], rtol=REL)
        solve(ci, cj, nrm, np.zeros(2), np.zeros(2), inv_mass, U, pn, pt)
        np.testing.assert_allclose(pn, [2.0 * m, m], rtol=REL)
        np.testing.assert_allclose(U, 0.0, atol=REL)


# ---------------------------------------------------------------- (b) friction cone


def test_single_sphere_on_wall_stick_and_slip():
    """One sphere pressed on the wall (n = -x) with normal speed u and slip w along y.

    P = m u (stops the normal motion). Stick impulse on the sphere: T = -m w y, allowed
    if m w <= mu m u, i.e. w <= mu u. Else slip: T = -mu m u y, leftover w - mu u.
    u = 2, mu = 0.5: w = 0.6 sticks (T = -0.6 m), w = 1.5 slips (T = -m, leftover 0.5).
    """
    m = 3.0
    for w, t_expected, leftover in ((0.6, -0.6 * m, 0.0), (1.5, -1.0 * m, 0.5)):
        U = np.array([[-2.0], [w], [0.0]])
        pn, pt, _ = solve([0], [-1], [[-1.0], [0.0], [0.0]], [0.0], [0.5], np.array([1.0 / m]), U)
        assert pn[0] == pytest.approx(2.0 * m, rel=REL)
        np.testing.assert_allclose(pt[:, 0], [0.0, t_expected, 0.0], rtol=REL, atol=1e-15)
        np.testing.assert_allclose(U[:, 0], [0.0, leftover, 0.0], atol=REL)


def friction_stack(w, theta, u, mu, m):
    """The (u, u) stack of test (a), the upper sphere slipping at w along
    s = (0, cos theta, sin theta) in the tangent plane, the lower one not."""
    s = np.array([0.0, math.cos(theta), math.sin(theta)])
    ci, cj, nrm, U, inv_mass = stack(u, u, m, tangential1=tuple(w * s[1:]))
    pn, pt, _ = solve(ci, cj, nrm, np.zeros(2), np.full(2, mu), inv_mass, U)
    return s, U, pn, pt


def test_stack_friction_stick_inside_the_cone():
    """Friction in the (u, u) stack, stick case.

    Normal impulses as in (a): P_w = 2 m u, P_p = m u (tangential impulses do not change
    normal speeds: all normals are along x). Stick means no tangential velocity left:
      sphere 1:  m w s - T_p = 0         ->  T_p = m w s      (T_p acts -T_p on j = 1)
      sphere 0:  0 + T_w + T_p = 0       ->  T_w = -m w s
    allowed when |T_p| = m w <= mu P_p = mu m u and |T_w| = m w <= mu P_w = 2 mu m u,
    i.e. w <= mu u. Here u = 1, mu = 0.4, w = 0.3 < 0.4: the slip is removed exactly.
    """
    m, u, mu, w = 2.0, 1.0, 0.4, 0.3
    s, U, pn, pt = friction_stack(w, 0.7, u, mu, m)
    np.testing.assert_allclose(pn, [2.0 * m * u, m * u], rtol=REL)
    np.testing.assert_allclose(pt[:, 1], m * w * s, rtol=REL, atol=1e-15)
    np.testing.assert_allclose(pt[:, 0], -m * w * s, rtol=REL, atol=1e-15)
    np.testing.assert_allclose(U, 0.0, atol=REL)  # normal and tangential motion stopped


def test_stack_friction_slip_outside_the_cone():
    """Friction in the (u, u) stack, slip case: w > mu u.

    The stick impulse m w of the pair exceeds mu P_p = mu m u: the pair slips with
      T_p = mu m u s     (|T_p| = mu P_p exactly, along the slip s of 1 relative to 0,
                          so that -T_p on sphere 1 opposes its slip)
    The wall then only has to stop sphere 0: T_w = -T_p = -mu m u s, inside its own cone
    (mu m u < mu P_w = 2 mu m u): the wall contact sticks. Leftover slip:
      sphere 1:  v_1t' = w s - T_p / m = (w - mu u) s;   sphere 0: v_0t' = 0.
    (PGS is coordinate descent on the kinetic energy over the cones; this point satisfies
    its optimality conditions, and the energy is strictly convex, so it is the limit.)
    u = 1, mu = 0.4, w = 1.0: T = 0.4 m, leftover 0.6 s.
    """
    m, u, mu, w = 2.0, 1.0, 0.4, 1.0
    s, U, pn, pt = friction_stack(w, -2.1, u, mu, m)
    np.testing.assert_allclose(pn, [2.0 * m * u, m * u], rtol=REL)
    assert np.linalg.norm(pt[:, 1]) == pytest.approx(mu * pn[1], rel=REL)
    np.testing.assert_allclose(pt[:, 1], mu * m * u * s, rtol=REL, atol=1e-15)
    np.testing.assert_allclose(pt[:, 0], -mu * m * u * s, rtol=REL, atol=1e-15)
    assert np.linalg.norm(pt[:, 0]) < mu * pn[0]  # the wall sticks
    np.testing.assert_allclose(U[:, 0], 0.0, atol=REL)
    np.testing.assert_allclose(U[:, 1], (w - mu * u) * s, rtol=REL, atol=REL)


def oblique_pair(slip, mu, m_i=1.0, m_j=3.0, c=2.0, e=0.5):
    """A pair along the oblique normal n = (1, 2, 2)/3 (no axis is normal or tangent),
    closing at c with a tangential slip of i relative to j, r_t = v_it - v_jt = ``slip``."""
    n_hat = np.array([1.0, 2.0, 2.0]) / 3.0
    U = np.zeros((3, 2))
    U[:, 0] = c * n_hat + slip
    inv_mass = np.array([1.0 / m_i, 1.0 / m_j])
    pn, pt, _ = solve([0], [1], n_hat[:, None], [-e * c], [mu], inv_mass, U)
    return n_hat, U, pn, pt


def test_oblique_pair_friction_stick_and_slip():
    """One pair, oblique normal: target -e c, so P = mu_red (1 + e) c (one pass is exact).

    The stick impulse on i is -mu_red r_t (it stops the slip: i gets -r_t m_j/(m_i+m_j),
    j gets +r_t m_i/(m_i+m_j)), allowed while mu_red |r_t| <= mu P, i.e.
    |r_t| <= mu (1 + e) c. Else the slide: T = -mu P r_t/|r_t| on i (along w = -r_t,
    the slip of j relative to i) and the leftover slip is r_t (1 - mu (1 + e) c / |r_t|).
    m_i = 1, m_j = 3: mu_red = 3/4; c = 2, e = 0.5: P = 2.25; mu = 0.3: mu (1 + e) c = 0.9.
    Slip along t = 0.6 (2, 1, -2)/3 + 0.8 (2, -2, 1)/3 (unit, normal to n):
    |r_t| = 0.5 sticks (T = -0.375 t), |r_t| = 1.5 slips (T = -0.675 t, leftover 0.6 t).
    """
    t_hat = 0.6 * np.array([2.0, 1.0, -2.0]) / 3.0 + 0.8 * np.array([2.0, -2.0, 1.0]) / 3.0
    mu_red, big_p = 0.75, 2.25
    for size, sticks in ((0.5, True), (1.5, False)):
        n_hat, U, pn, pt = oblique_pair(size * t_hat, 0.3)
        assert pn[0] == pytest.approx(big_p, rel=REL)
        rel = U[:, 0] - U[:, 1]
        assert rel @ n_hat == pytest.approx(-0.5 * 2.0, rel=REL)  # bounced at -e c
        if sticks:
            np.testing.assert_allclose(pt[:, 0], -mu_red * size * t_hat, rtol=REL, atol=REL)
            np.testing.assert_allclose(rel - (rel @ n_hat) * n_hat, 0.0, atol=REL)
        else:
            np.testing.assert_allclose(pt[:, 0], -0.3 * big_p * t_hat, rtol=REL, atol=REL)
            assert np.linalg.norm(pt[:, 0]) == pytest.approx(0.3 * pn[0], rel=REL)
            np.testing.assert_allclose(rel - (rel @ n_hat) * n_hat, (size - 0.9) * t_hat, atol=REL)


# ---------------------------------------------------------------- (c) momentum


def cluster(seed, n=30, mu_max=0.8):
    """~30 spheres of random masses in a tight random cluster; contacts: pairs closer than
    2.3 radii, normals from the positions; random targets, friction and warm starts."""
    rng = np.random.default_rng(seed)
    R = rng.uniform(0.0, 3.0, (3, n))
    a = 0.5
    i, j = np.triu_indices(n, 1)
    d = np.linalg.norm(R[:, j] - R[:, i], axis=0)
    keep = d < 2.3 * a
    ci, cj = i[keep].astype(np.int64), j[keep].astype(np.int64)
    nrm = np.ascontiguousarray((R[:, cj] - R[:, ci]) / d[keep])
    m = ci.size
    inv_mass = 1.0 / rng.uniform(0.5, 4.0, n)
    U = rng.normal(0.0, 1.0, (3, n))
    target = rng.uniform(-0.2, 0.2, m)
    mu = rng.uniform(0.0, mu_max, m)
    pn = rng.uniform(0.0, 0.5, m)
    pt = rng.normal(0.0, 0.1, (3, m))
    pt -= (pt * nrm).sum(axis=0) * nrm
    return ci, cj, nrm, target, mu, inv_mass, U, pn, pt


def momentum(U, inv_mass):
    return (U / inv_mass).sum(axis=1)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_pair_contacts_conserve_momentum(seed):
    # Every pair impulse acts equal and opposite, so sum_i m_i U_i is unchanged by
    # apply_impulses (warm start) and by the passes, to round-off.
    ci, cj, nrm, target, mu, inv_mass, U, pn, pt = cluster(seed)
    assert ci.size > 40
    scale = np.abs(U / inv_mass).sum()
    p0 = momentum(U, inv_mass)
    apply_impulses(ci, cj, nrm, pn, pt, inv_mass, U)
    p1 = momentum(U, inv_mass)
    np.testing.assert_allclose(p1, p0, rtol=0, atol=1e-14 * scale)
    passes, _ = sequential_impulses(ci, cj, nrm, target, mu, inv_mass, U, pn, pt, 5000, 1e-13, 1.0, 0.0)
    p2 = momentum(U, inv_mass)
    np.testing.assert_allclose(p2, p0, rtol=0, atol=1e-13 * scale)
    assert passes > 1 and np.any(U != 0.0)
    # and the projection held at every contact: P >= 0, |T| <= mu P
    assert np.all(pn >= 0.0)
    assert np.all(np.linalg.norm(pt, axis=0) <= mu * pn * (1 + 1e-12) + 1e-300)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_converged_cluster_meets_the_contact_conditions(seed):
    # The fixed point of the passes, contact by contact: a loaded contact closes at its
    # target, an open one no faster; friction inside the cone leaves no slip, friction on
    # the cone's edge points along w = -(r_t), the slip of j relative to i.
    ci, cj, nrm, target, mu, inv_mass, U, pn, pt = cluster(seed, mu_max=3.0)  # some stick
    apply_impulses(ci, cj, nrm, pn, pt, inv_mass, U)
    solve(ci, cj, nrm, target, mu, inv_mass, U, pn, pt, tolerance=1e-14)
    r = U[:, ci] - U[:, cj]
    c = (r * nrm).sum(axis=0)
    r_t = r - c * nrm
    loaded = pn > 0.0
    assert loaded.sum() > 5 and (~loaded).sum() > 5
    np.testing.assert_allclose(c[loaded], target[loaded], rtol=0, atol=1e-10)
    assert np.all(c[~loaded] <= target[~loaded] + 1e-10)
    t = np.linalg.norm(pt, axis=0)
    edge = loaded & (t > mu * pn * (1 - 1e-9))
    inside = loaded & ~edge  # (an open contact, P = 0, carries no friction: T = 0)
    assert edge.sum() > 3 and inside.sum() > 3
    np.testing.assert_allclose(r_t[:, inside], 0.0, atol=1e-10)
    slipping = edge & (np.linalg.norm(r_t, axis=0) > 1e-6)
    assert slipping.sum() > 3
    cos = (pt[:, slipping] * r_t[:, slipping]).sum(axis=0) / (
        t[slipping] * np.linalg.norm(r_t[:, slipping], axis=0)
    )
    np.testing.assert_allclose(cos, -1.0, atol=1e-9)


def test_wall_contacts_change_momentum_by_their_impulse():
    # The check can fail: a wall contact does change the momentum, by exactly its own
    # impulse -P n + T (the pairs still cancel): add wall contacts to the cluster.
    ci, cj, nrm, target, mu, inv_mass, U, pn, pt = cluster(3)
    low = np.nonzero(np.arange(inv_mass.size) % 3 == 0)[0]
    ci = np.concatenate([ci, low]).astype(np.int64)
    cj = np.concatenate([cj, np.full(low.size, -1)]).astype(np.int64)
    nrm = np.ascontiguousarray(np.concatenate([nrm, np.tile([[-1.0], [0.0], [0.0]], low.size)], axis=1))
    target = np.concatenate([target, np.zeros(low.size)])
    mu = np.concatenate([mu, np.full(low.size, 0.3)])
    pn = np.zeros(ci.size)
    pt = np.zeros((3, ci.size))
    U[0, low] = -np.abs(U[0, low]) - 0.5  # moving into the wall
    scale = np.abs(U / inv_mass).sum()
    p0 = momentum(U, inv_mass)
    sequential_impulses(ci, cj, nrm, target, mu, inv_mass, U, pn, pt, 5000, 1e-13, 1.0, 0.0)
    wall = cj < 0
    wall_impulse = (-pn[wall] * nrm[:, wall] + pt[:, wall]).sum(axis=1)
    assert wall_impulse[0] > 0.1 * scale / inv_mass.size  # the wall pushed back
    np.testing.assert_allclose(momentum(U, inv_mass) - p0, wall_impulse, rtol=0, atol=1e-13 * scale)


# ---------------------------------------------------------------- (d) a head-on impact


E0, E_MIN, V_STAR = 0.5, 0.2, 10.0


def head_on(u_i, u_j, m_i, m_j, e0=E0, e_min=E_MIN, v_star=V_STAR):
    """Touching spheres along n = (1, 2, 2)/3, normal speeds u_i, u_j, a common
    tangential velocity (no slip), no smooth push: targets + passes."""
    n_hat = np.array([1.0, 2.0, 2.0]) / 3.0
    t_hat = np.array([2.0, 1.0, -2.0]) / 3.0  # orthogonal to n_hat
    radius = np.array([0.4, 0.6])
    R = np.ascontiguousarray(np.stack([np.zeros(3), 1.0 * n_hat], axis=1) + 5.0)
    V = np.ascontiguousarray(np.stack([u_i * n_hat + 0.7 * t_hat, u_j * n_hat + 0.7 * t_hat], axis=1))
    A = np.zeros((3, 2))
    inv_mass = np.array([1.0 / m_i, 1.0 / m_j])
    ci = np.array([0], np.int64)
    cj = np.array([1], np.int64)
    nrm, gap, closing, push, mu_red = np.empty((3, 1)), *(np.empty(1) for _ in range(4))
    contact_geometry(ci, cj, R, V, A, radius, inv_mass, 0.0, -1.0, nrm, gap, closing, push, mu_red)
    dt = 1e-3
    target, impact, e_used = np.empty(1), np.empty(1, np.bool_), np.empty(1)
    contact_targets(
        ci,
        cj,
        radius,
        gap,
        closing,
        push,
        np.zeros(1),
        dt,
        0.01 * dt,
        1e-3,
        1e-3,
        0.2,
        e0,
        e_min,
        v_star,
        target,
        impact,
        e_used,
    )
    U = V.copy()
    pn, pt, _ = solve(ci, cj, nrm, target, [0.5], inv_mass, U)
    return n_hat, t_hat, U, pn, pt, target, impact, e_used


@pytest.mark.parametrize(
    "u_i, u_j, m_i, m_j, e",
    [
        # dv = |u_j - u_i| = 3: e = max(0.5 (1 - 3/10), 0.2) = 0.35
        (2.0, -1.0, 1.0, 3.0, 0.35),
        # dv = 1: e = 0.5 * 0.9 = 0.45; both move the same way, i catches up with j
        (4.0, 3.0, 2.0, 0.5, 0.45),
        # dv = 8 > 6 m/s: e = max(0.5 * 0.2, 0.2) = e_min = 0.2
        (5.0, -3.0, 1.5, 1.5, 0.2),
    ],
)
def test_head_on_impact_restitution(u_i, u_j, m_i, m_j, e):
    """u_j' - u_i' = -e (u_j - u_i) with the restitution law's e [docs/model.md §3].

    The pair touches (gap ~ 0 <= skin) and closes at c = u_i - u_j > 0 with no push:
    an impact, target -bounce = -(e c - 0) = -e c. One normal contact, so the pass
    reaches it exactly: c' = u_i' - u_j' = -e c. With momentum conserved,
      u_i' = (m_i u_i + m_j u_j - m_j e (u_i - u_j)) / (m_i + m_j)
      u_j' = (m_i u_i + m_j u_j + m_i e (u_i - u_j)) / (m_i + m_j)
    (docs/model.md §3 with no smooth force); P = mu_red (1 + e) c. The common tangential
    velocity is untouched (no slip, no friction impulse).
    """
    n_hat, t_hat, U, pn, pt, target, impact, e_used = head_on(u_i, u_j, m_i, m_j)
    c = u_i - u_j
    assert impact[0] and e_used[0] == pytest.approx(e, rel=REL)
    assert target[0] == pytest.approx(-e * c, rel=REL)
    ui, uj = U[:, 0] @ n_hat, U[:, 1] @ n_hat
    assert uj - ui == pytest.approx(-e * (u_j - u_i), rel=REL)
    total = m_i + m_j
    assert ui == pytest.approx((m_i * u_i + m_j * u_j - m_j * e * c) / total, rel=REL, abs=REL)
    assert uj == pytest.approx((m_i * u_i + m_j * u_j + m_i * e * c) / total, rel=REL, abs=REL)
    assert pn[0] == pytest.approx(m_i * m_j / total * (1.0 + e) * c, rel=REL)
    np.testing.assert_allclose([U[:, 0] @ t_hat, U[:, 1] @ t_hat], [0.7, 0.7], rtol=REL)
    np.testing.assert_allclose(pt, 0.0, atol=REL * pn[0])  # round-off of the slip only


def test_head_on_constant_restitution():
    # a constant coefficient is e0 with v_star = inf: e = 0.5 whatever the speed (dv = 40)
    n_hat, _, U, _, _, _, impact, e_used = head_on(30.0, -10.0, 1.0, 2.0, v_star=math.inf)
    assert impact[0] and e_used[0] == 0.5
    assert U[:, 1] @ n_hat - U[:, 0] @ n_hat == pytest.approx(0.5 * 40.0, rel=REL)


def test_head_on_separating_pair_is_left_alone():
    # The check can fail: a touching pair that separates (c < 0) is no impact; its target
    # is gap/dt ~ 0 > c, so no impulse is applied and the velocities stay as they were.
    n_hat, _, U, pn, _, target, impact, _ = head_on(-1.0, 2.0, 1.0, 1.0)
    assert not impact[0] and target[0] >= 0.0
    assert pn[0] == 0.0
    assert (U[:, 0] @ n_hat, U[:, 1] @ n_hat) == pytest.approx((-1.0, 2.0), rel=REL)
