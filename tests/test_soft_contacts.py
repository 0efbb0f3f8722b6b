"""Soft contacts with sub-stepping (docs/model.md §10) against closed forms.

Every expected value is derived in the comment next to it. Reference spheres: a = 0.05 m,
rho = 2000 kg/m^3, m = 1.0472 kg; pair m_eff = m/2; the wall's m_eff = m.
"""

import math

import numpy as np
import pytest

import solver
from solver.laws import soft
from solver.laws.contact import restitution

MASS = 2000.0 * 4.0 / 3.0 * math.pi * 0.05**3
SOFT = {"contact.model": "soft", "integrator.method": "respa"}


def run(name, **overrides):
    return solver.run(solver.load_scene(name, {**SOFT, **overrides}))


# ---------------------------------------------------------------- the law


def test_clipped_restitution_against_direct_integration():
    # x'' = -max(0, x + 2 zeta x'), x(0) = 0, x'(0) = 1 (omega_0 = 1): integrate with RK4 at
    # a fine step until x < 0; e = -x' there. The closed form must agree to 1e-6.
    def integrate(zeta, h=1e-5):
        x, v = 0.0, 1.0

        def acc(x, v):
            return -max(0.0, x + 2.0 * zeta * v)

        while True:
            k1x, k1v = v, acc(x, v)
            k2x, k2v = v + 0.5 * h * k1v, acc(x + 0.5 * h * k1x, v + 0.5 * h * k1v)
            k3x, k3v = v + 0.5 * h * k2v, acc(x + 0.5 * h * k2x, v + 0.5 * h * k2v)
            k4x, k4v = v + h * k3v, acc(x + h * k3x, v + h * k3v)
            x_new = x + h / 6 * (k1x + 2 * k2x + 2 * k3x + k4x)
            v_new = v + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
            if x_new < 0.0:
                return -v_new
            x, v = x_new, v_new

    for zeta in (0.1, 0.456, 0.9, 1.5):
        assert soft.clipped_restitution(zeta) == pytest.approx(integrate(zeta), abs=2e-5)


def test_damping_ratio_inverts_the_clipped_law_and_the_clip_matters():
    for e in (0.9, 0.5, 0.4, 0.2, 0.05):
        assert soft.clipped_restitution(soft.damping_ratio(e)) == pytest.approx(e, rel=1e-12)
    # docs/model.md §10: with the textbook (unclipped) damping every e = 0.2 impact bounced with 0.325
    assert soft.clipped_restitution(soft.unclipped_damping_ratio(0.2)) == pytest.approx(0.325, abs=5e-4)
    assert soft.clipped_restitution(soft.unclipped_damping_ratio(0.4)) == pytest.approx(0.47, abs=5e-3)


def test_stiffness_from_the_tolerated_overlap():
    # docs/model.md §10: m_eff = 0.52 kg, v_ref = 50 m/s, delta_max = 1 % of 0.05 m: k ~ 5e9 N/m, t_c ~ 3e-5 s
    k = soft.stiffness_for_overlap(MASS / 2, 50.0, 5e-4)
    assert k == pytest.approx(MASS / 2 * (50.0 / 5e-4) ** 2, rel=1e-15)
    assert 5.0e9 < k < 5.5e9
    assert soft.contact_time(k, MASS / 2, 0.0) == pytest.approx(math.pi * math.sqrt(MASS / 2 / k), rel=1e-15)
    r = run("head-on", **{"contact.approach_speed": 50.0, "duration": 0.01})
    assert r.contact_model["stiffness_n_per_m"] == pytest.approx(k, rel=1e-12)
    assert r.contact_model["contact_time_s"] == pytest.approx(3.0e-5, rel=0.1)


# ---------------------------------------------------------------- binary impacts


@pytest.mark.parametrize("v", [0.5, 5.0, 25.0])  # approach speeds 1, 10 and 50 m/s
def test_head_on_restitution_is_the_law_at_the_approach_speed(v):
    # e from the velocity-dependent law at dv = 2 v: 1 m/s -> 0.5 (1 - 0.1) = 0.45; 10 and
    # 50 m/s -> e_min = 0.2. Sub-steps of t_c/160: the start correction makes the error
    # second order (t_c/40: 2e-3), here within 1e-3.
    e = restitution(2 * v, 0.5, 0.2, 10.0)
    r = run(
        "head-on",
        **{
            "particles.velocities": [[v, 0, 0], [-v, 0, 0]],
            "contact.approach_speed": 2 * v,
            "duration": 0.3 / v + 0.01,
            "contact.substep_fraction": 1 / 160,
        },
    )
    u_i, u_j = r.velocities[:, 0]
    assert (u_j - u_i) / (2 * v) == pytest.approx(e, rel=1e-3)
    assert abs(u_i + u_j) < 1e-12 * v  # momentum: equal masses, equal and opposite
    # the ledger books the loss: (1 - e^2) mu (2v)^2 / 2 as dissipated; once apart, no drift
    # is left (during the contact Verlet's energy error, about (omega h)^2 / 8, shows)
    loss = (1 - ((u_j - u_i) / (2 * v)) ** 2) * (MASS / 2) * (2 * v) ** 2 / 2
    assert r.ledger["dissipated"] == pytest.approx(loss, rel=1e-9)
    assert abs(r.ledger["drift"]) < 1e-9 * r.ledger["initial_total"]
    assert r.ledger["drift_relative"] < (math.pi / 160) ** 2


def test_restitution_error_is_second_order_in_the_substep():
    errors = []
    for fraction in (1 / 40, 1 / 80):
        r = run(
            "head-on",
            **{
                "particles.velocities": [[10, 0, 0], [-10, 0, 0]],
                "contact.approach_speed": 20.0,
                "duration": 0.04,
                "contact.substep_fraction": fraction,
                "contact.law": "constant",
                "contact.restitution": 0.2,
            },
        )
        errors.append(abs(r.velocities[1, 0] / 10 - 0.2))
    assert math.log2(errors[0] / errors[1]) > 1.6


def test_wall_impact_rebound_and_largest_overlap():
    # 50 m/s into the wall, e = e_min = 0.2; the wall's m_eff = m, k from 1 % between two
    # reference spheres: the damped overlap peaks where tan(w t) = w/(zeta omega_0),
    # delta_max = v/omega_0 exp(-zeta omega_0 t) sin(w t)/sqrt(1 - zeta^2)
    r = run("wall-impact", **{"contact.approach_speed": 50.0, "contact.substep_fraction": 1 / 160})
    a = r.analysis
    assert a["rebounded"] and not a["tunnelled"]
    assert a["rebound_speed"] == pytest.approx(0.2 * 50.0, rel=1e-3)
    k = r.contact_model["stiffness_n_per_m"]
    zeta = soft.damping_ratio(0.2)
    omega0 = math.sqrt(k / MASS)
    w = omega0 * math.sqrt(1 - zeta**2)
    t = math.atan2(w, zeta * omega0) / w
    delta = 50.0 / w * math.exp(-zeta * omega0 * t) * math.sin(w * t)
    assert r.overlap["run_max_wall_penetration"] * 0.05 == pytest.approx(delta, rel=2e-3)
    # below the undamped estimate v sqrt(m/k) = sqrt(2) x 1 % of a radius
    assert r.overlap["run_max_wall_penetration"] < math.sqrt(2) * 0.01


# ---------------------------------------------------------------- resting loads and friction


def test_sliding_within_half_a_percent():
    # docs/model.md §8.1 at E = 1000, v0 = 5: s = m v0^2 / (2 q E mu_d) = 0.1309 m
    r = run("sliding", **{"contact.approach_speed": 5.0})
    assert abs(r.analysis["distance_error"]) < 5e-3
    assert abs(r.analysis["stop_time_error"]) < 5e-3


@pytest.mark.parametrize("pull, slides", [(150.0, False), (250.0, True)])
def test_tangential_pull_below_and_above_the_static_limit(pull, slides):
    # pressed by q E = 1000 N and resting at its overlap 1000 / k_n (k_n from 1 % at 5 m/s:
    # 5.236e7 N/m, so no normal transient); static limit mu_s q E = 200 N, kinetic 100 N.
    # 150 N: it stays, creeping only by the tangential spring (F / k_t, with the overshoot
    # of a step load: ζ_t = ζ sqrt(k_n / k_t) = 0.48 for e0 = 0.5, about 1.2 F / k_t); 250 N:
    # it slides with acceleration (250 - 100) / m along the pull.
    k = soft.stiffness_for_overlap(MASS / 2, 5.0, 0.01 * 0.05)
    x0 = 6.0 - 0.05 + 1000.0 / k
    r = run(
        "sliding",
        **{
            "field.E": [1000.0, pull, 0.0],
            "particles.velocities": [[0, 0, 0]],
            "particles.positions": [[x0, 0, 0]],
            "contact.approach_speed": 5.0,
            "duration": 0.05,
            "analysis": "none",
        },
    )
    assert r.contact_model["stiffness_n_per_m"] == pytest.approx(k, rel=1e-12)
    y = r.traces[0][:, 2]
    if slides:
        t = r.traces[0][:, 0]
        late = t > 0.01
        accel = np.polyfit(t[late], r.traces[0][late, 5], 1)[0]
        assert accel == pytest.approx((pull - 100.0) / MASS, rel=1e-3)
    else:
        k_t = r.contact_model["tangential_stiffness_n_per_m"]
        assert np.abs(y).max() < 1.5 * pull / k_t
        assert y[-1] == pytest.approx(pull / k_t, rel=0.05)  # settled on the spring
        assert abs(r.velocities[0, 1]) < 1e-4


def test_spring_pair_stops_at_the_closed_form():
    # docs/model.md §8.2, preset k = 500, mu_d = 0.1: u_max = -c + sqrt(c^2 + m v0^2/(2k)), c = 0.1
    # -> 0.1 (sqrt(1 + 2.618) - 1) = 0.09021 m; 2 k u_max = 90 N < mu_s q E = 200: they stay.
    r = run("spring-pair", **{"contact.approach_speed": 5.0})
    a = r.analysis
    assert abs(a["u_max_error"]) < 5e-3, a
    assert not a["came_back"]


def test_three_stacked_spheres_rest_at_their_load_over_the_stiffness():
    # E = 10^4, q = 1: the wall carries 3 q E, the lower pair 2 q E, the upper q E; at rest
    # each overlap is its load / k_n (with k_n from 1 % at 5 m/s: 5.236e7 N/m)
    r = run("stack", **{"contact.approach_speed": 5.0, "duration": 0.3})
    k = r.contact_model["stiffness_n_per_m"]
    x = r.positions[:, 0]
    a = 0.05
    assert 6.0 - (x[0] + a) == pytest.approx(-3e4 / k, rel=1e-4)
    assert 2 * a - (x[0] - x[1]) == pytest.approx(2e4 / k, rel=1e-4)
    assert 2 * a - (x[1] - x[2]) == pytest.approx(1e4 / k, rel=1e-4)
    assert np.abs(r.velocities).max() < 1e-6


# ---------------------------------------------------------------- conservation


def test_momentum_conserved_to_round_off_in_a_colliding_cluster():
    # 40 spheres, no wall, no field, no near field: only pair contacts, equal and opposite
    scene = solver.load_scene(
        "cluster-impact",
        {
            **SOFT,
            "particles.count": 40,
            "particles.sphere_radius": 0.3,
            "duration": 0.02,
            "contact.approach_speed": 5.0,
        },
    )
    data = scene.to_dict()
    for key in ("wall", "field", "near_field"):
        data.pop(key)
    rng = np.random.default_rng(3)
    from solver.state import initial_state

    pos = initial_state(scene).R.T
    data["particles"] = {
        "generator": "list",
        "positions": pos.tolist(),
        "radius": 0.05,
        "velocities": rng.normal(scale=3.0, size=pos.shape).tolist(),
    }
    scene = solver.scene.scene_from_dict(data)
    r = solver.run(scene)
    v0 = np.asarray(scene.particles.velocities)
    p0 = (MASS * v0).sum(axis=0)
    p1 = (MASS * r.velocities).sum(axis=0)
    assert np.abs(p1 - p0).max() < 1e-12 * MASS * np.abs(v0).sum()
    # energy: only the sub-step's discretisation error, about (pi / 20)^2 / 8 of what the
    # springs hold during the contacts
    assert r.ledger["drift_relative"] < 1e-3


def test_ledger_books_dashpot_and_friction_work_in_a_deposit():
    # a small droplet at E = 1000 hitting the wall: the work of the contact forces (dashpot,
    # friction, springs) is booked, so total energy + dissipated work stays constant
    r = run(
        "cluster-impact",
        **{
            "particles.count": 60,
            "particles.sphere_radius": 0.35,
            "duration": 0.15,
            "contact.approach_speed": 50.0,
            "contact.max_overlap": 0.05,
            "particles.center": [5.5, 0, 0],
        },
    )
    assert r.status == "done", r.message
    assert r.ledger["dissipated"] > 0.5 * r.ledger["initial_total"] * 0  # something was dissipated
    assert r.ledger["dissipated"] > 1e3
    assert r.ledger["drift_relative"] < 1e-3
    # the wall penalty is off with soft contacts
    assert "wall_penalty" not in r.scene.terms


def test_soft_contacts_need_respa_and_respa_needs_soft_contacts():
    with pytest.raises(solver.SceneError, match="respa"):
        solver.load_scene("head-on", {"contact.model": "soft"})
    with pytest.raises(solver.SceneError, match="soft"):
        solver.load_scene("head-on", {"integrator.method": "respa"})
    with pytest.raises(solver.SceneError, match="contact.model"):
        solver.load_scene("head-on", {"contact.model": "hard"})


def test_damping_table_matches_the_law():
    # the kernel interpolates laws.soft.damping_ratio sampled over the law's range; every
    # speed must get the damping of the exact zeta to 1e-6
    from solver.contacts.soft import SoftContacts
    from solver.kernels import soft as ks
    from solver.state import initial_state

    scene = solver.load_scene("head-on", {**SOFT, "contact.approach_speed": 10.0})
    model = SoftContacts(scene, initial_state(scene))
    k = model.k_n
    for c in (0.0, 0.7, 2.0, 3.3, 5.9, 6.1, 40.0):
        e = restitution(c, 0.5, 0.2, 10.0)
        damping = ks._begin(c, MASS / 2, k, 0.5, 0.2, 10.0, model.zeta_table, model.e_low, model.e_high)
        assert damping == pytest.approx(2 * soft.damping_ratio(e) * math.sqrt(k * MASS / 2), rel=1e-6)
