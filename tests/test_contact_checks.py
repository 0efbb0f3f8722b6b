"""The checks of docs/model.md §3 ("where the literal rule fails"), run through the
real wall-contact, friction and integrator code.

Expected values are the closed forms of docs/model.md §8.1 and 8.4, derived in the comments.
"""

import math

import numpy as np
import pytest

import solver
from solver.exact import sliding as exact_sliding

MASS = 2000.0 * 4.0 / 3.0 * math.pi * 0.05**3  # 1.0472 kg: rho = 2000, a = 0.05


def run(name, **overrides):
    return solver.run(solver.load_scene(name, overrides))


# ---------------------------------------------------------------- failure 1: resting load


def test_sliding_converges_to_analytic_stop_with_default_steps():
    # docs/model.md §8.1 at E = 1000, v0 = 5: decel = mu_d q E / m = 0.1 * 1000 / 1.0472 = 95.49 m/s^2,
    # T = 5 / 95.49 = 0.05236 s, s = 25 / (2 * 95.49) = 0.13090 m. Must hold within 0.5 %.
    r = run("sliding")
    a = r.analysis
    assert a["distance_exact"] == pytest.approx(0.1308997, rel=1e-6)
    assert abs(a["distance_error"]) < 5e-3
    assert abs(a["stop_time_error"]) < 5e-3
    assert a["s_t_max_error"] < 5e-3
    # the particle stays on the wall: no lift-off, no sinking into the penalty
    assert a["max_wall_gap"] < 1e-6
    assert r.overlap["run_max_wall_penetration"] < 1e-6
    assert not r.warnings


@pytest.mark.parametrize("E, v0", [(100.0, 1.0), (1000.0, 1.0), (100.0, 5.0)])
def test_sliding_other_fields_and_speeds(E, v0):
    duration = 1.2 * exact_sliding(v0, MASS, E, 0.1)["stop_time"] + 0.01
    r = run("sliding", **{"field.E": [E, 0, 0], "particles.velocities": [[0, v0, 0]], "duration": duration})
    assert abs(r.analysis["distance_error"]) < 5e-3, r.analysis


def test_coarse_step_warning_fires_and_recommended_dt_passes():
    # At E = 10^4 the stop takes m v0 / (q E mu_d) = 5.2 ms, two or three steps of dt_max:
    # without the step limits the run must say so, and the dt it recommends must bring the
    # slide within 0.5 %.
    free = solver.load_setting("no-step-limits")
    r = run("sliding", **{**free, "field.E": [1e4, 0, 0], "duration": 0.02})
    assert r.warnings and "coarse step" in r.warnings[0]
    recommended = float(r.warnings[0].rsplit("<=", 1)[1].split()[0])
    # the stop needs min(20, ceil(sqrt(s / (1e-3 a)))) steps: s = 0.01309 m = 0.262 a -> 17
    ref = exact_sliding(5.0, MASS, 1e4, 0.1)
    needed = min(20, math.ceil(math.sqrt(ref["distance"] / 0.05 / 1e-3)))
    assert needed == 17
    assert recommended == pytest.approx(ref["stop_time"] / needed, rel=0.2)
    fine = run(
        "sliding",
        **{
            **free,
            "field.E": [1e4, 0, 0],
            "duration": 0.02,
            "integrator.dt_max": recommended,
            "integrator.dt0": recommended,
        },
    )
    assert abs(fine.analysis["distance_error"]) < 5e-3, fine.analysis
    assert not fine.warnings


def test_step_limits_resolve_the_stop_by_themselves():
    # docs/model.md §10: the coarse-step warning turned into a limit. With the default settings
    # the same slide takes the 17 steps the warning asked for, and is right; the limits act
    # only while it slides (afterwards the step grows back to dt_max).
    r = run("sliding", **{"field.E": [1e4, 0, 0], "duration": 0.05})
    assert not r.warnings
    assert abs(r.analysis["distance_error"]) < 5e-3, r.analysis
    T = exact_sliding(5.0, MASS, 1e4, 0.1)["stop_time"]
    assert 17 <= r.steps["accepted"] - (0.05 - T) / 2.5e-3 < 60
    assert r.steps["dt_max"] == pytest.approx(2.5e-3)
    assert r.steps["limit_retries"] + r.steps["limited_steps"] > 0


def test_step_limits_bound_the_closing_displacement_at_an_impact():
    # 50 m/s into the wall: with the limits no step moves the particle by more than 0.1 a
    # relative to the wall while it closes (0.1 * 0.05 / 50 = 1e-4 s); without them the
    # controller alone takes steps of 2.5e-3 s.
    # (far from the wall no contact is a candidate and the step is the controller's)
    r = run("wall-impact")
    x = r.traces[0][:, 1]
    v = r.traces[0][:, 4]
    gap_end = 6.0 - x[1:] - 0.05
    near = (v[:-1] > 0) & (gap_end < 0.1 * 0.05)
    assert near.sum() >= 2
    assert np.all(np.diff(x)[near] <= 0.1 * 0.05 * (1 + 1e-9))
    assert r.analysis["rebound_speed"] == pytest.approx(10.0, rel=1e-2)
    free = run("wall-impact", **solver.load_setting("no-step-limits"))
    xf, vf = free.traces[0][:, 1], free.traces[0][:, 4]
    near_free = (vf[:-1] > 0) & (6.0 - xf[1:] - 0.05 < 0.1 * 0.05)
    assert np.diff(xf)[near_free].max() > 0.1 * 0.05


def _stated_error(warning: str) -> float:
    return float(warning.split("off by up to about", 1)[1].split("%")[0]) / 100.0


@pytest.mark.parametrize("method, phi", [("euler", 0.5), ("fixed-phi", 1.0)])
def test_coarse_step_warning_knows_the_order_of_the_method(method, phi):
    # First-order methods slide s/N too far in N steps (constant deceleration: Euler's
    # sum of v_n dt exceeds the integral by a T dt / 2 = s / N). At dt = 1 ms the slide of
    # 52 ms takes 53 steps: about 1.9 %. The warning must say so (it used to stay silent:
    # it assumed 100/N^2 %) and its recommended step must bring the error to 0.25 %.
    r = run("sliding", **{"integrator.method": method, "integrator.phi": phi, "integrator.dt0": 1e-3})
    err = abs(r.analysis["distance_error"])
    assert 0.015 < err < 0.025
    assert len(r.warnings) == 1 and "order 1" in r.warnings[0]
    assert _stated_error(r.warnings[0]) == pytest.approx(err, rel=0.2)
    recommended = float(r.warnings[0].rsplit("<=", 1)[1].split()[0])
    fine = run(
        "sliding", **{"integrator.method": method, "integrator.phi": phi, "integrator.dt0": recommended}
    )
    assert abs(fine.analysis["distance_error"]) < 3e-3
    # the trapezoidal rule at the same step is second order: no warning, and it is right
    trapezoid = run("sliding", **{"integrator.method": "fixed-phi", "integrator.dt0": 1e-3})
    assert not trapezoid.warnings and abs(trapezoid.analysis["distance_error"]) < 1e-3


@pytest.mark.parametrize("mu_s, comes_back", [(0.10, True), (0.14, False)])
def test_spring_pair_static_test_at_a_stop_within_the_step(mu_s, comes_back):
    # docs/model.md §8.2 with mu_d = 0.05, k = 500, E = 1000: u_max = -c + sqrt(c^2 + m v0^2/(2k)),
    # c = mu_d q E / (2k) = 0.05, m v0^2 / (2k) = 1.0472 * 25 / 1000: u_max = 0.11935 m; the
    # spring pulls each with 2 k u_max = 119.4 N against the static limit mu_s q E: with
    # mu_s = 0.10 (100 N) they come back, with 0.14 (140 N) they stay. The stop falls inside
    # a step; the static test must be made there (it used to see the overshoot and let go).
    r = run(
        "spring-pair", **{"contact.friction_dynamic": 0.05, "contact.friction_static": mu_s, "duration": 0.15}
    )
    a, b = r.traces[0], r.traces[1]
    u = 0.5 * (np.linalg.norm(b[:, 1:4] - a[:, 1:4], axis=1) - 0.5)
    assert u.max() == pytest.approx(0.11935, rel=5e-3)
    assert (u[-1] < u.max() - 1e-3 * u.max()) == comes_back
    if not comes_back:
        assert np.abs(b[-20:, 4:7] - a[-20:, 4:7]).max() < 1e-6  # at rest, held by static friction


def test_friction_off_makes_sliding_fail():
    # The check can fail: without friction the particle never stops.
    r = run("sliding", **{"contact.friction_dynamic": 0.0, "contact.friction_static": 0.0})
    assert r.analysis["stop_time"] is None
    assert r.analysis["distance"] > 2 * 0.1309  # twice the slide with friction


# ---------------------------------------------------------------- failure 2: impacts at large steps


def test_wall_impact_rebound_and_penetration_default_settings():
    # 50 m/s > 6 m/s, so e = e_min = 0.2: it must leave at 10 m/s within 1 %,
    # penetrating at most 5 % of a radius.
    r = run("wall-impact")
    a = r.analysis
    assert a["rebounded"] and a["restitution"] == 0.2
    assert abs(a["rebound_ratio_error"]) < 0.01
    assert a["max_penetration"] < 0.05
    assert not a["tunnelled"]


@pytest.mark.parametrize("dt", [1e-4, 5e-4, 1e-3, 2.5e-3])
@pytest.mark.parametrize("phase", [0.0, 0.17, 0.5, 0.83])
def test_wall_impact_at_fixed_steps_and_arrival_phases(dt, phase):
    # Start so that the particle reaches the wall at a chosen fraction of a step:
    # contact distance 6 - 0.05 = 5.95, travel (10 + phase) steps at 50 m/s.
    x0 = 5.95 - 50.0 * dt * (10.0 + phase)
    r = run(
        "wall-impact",
        **{
            "integrator.method": "fixed-phi",
            "integrator.dt0": dt,
            "particles.positions": [[x0, 0, 0]],
            "duration": 30 * dt,
        },
    )
    a = r.analysis
    assert r.status == "done", r.message
    assert not a["tunnelled"]
    assert a["rebounded"]
    assert abs(a["rebound_ratio_error"]) < 0.01
    assert a["max_penetration"] < 0.05
    # it does not turn back farther from the wall than c dt + skin
    assert a["turning_gap"] <= (50.0 * dt + 1e-3 * 0.05) / 0.05 + 1e-12


def test_paper_literal_impulse_entry_penetrates_at_large_steps():
    # The paper's eq. 4.2 moves the jump only by phi dt J/m: at dt = 0.0025 the particle
    # keeps going into the wall; the literal contact rule detects only after touching.
    r = run(
        "wall-impact",
        **{
            "integrator.method": "fixed-phi",
            "integrator.dt0": 2.5e-3,
            "integrator.impulse_entry": "paper",
            "contact.rule": "paper",
            "particles.positions": [[5.95 - 50 * 2.5e-3 * 10.5, 0, 0]],
            "duration": 0.075,
        },
    )
    # the penalty then has to stop it: it penetrates deeply, or the fixed point diverges
    assert r.status == "failed" or r.analysis["max_penetration"] > 0.05
    if r.status == "failed":
        assert "did not converge" in r.message


# ---------------------------------------------------------------- failure 3: kinetic friction


def test_kinetic_until_stop_not_sticking_early():
    # At E = 10^4 with a fine step the contact must keep sliding against mu_d until the
    # speed is gone: testing against mu_s each step would stick it at ~mu_s qE dt / m.
    dt = 2.5e-4
    r = run(
        "sliding", **{"field.E": [1e4, 0, 0], "duration": 0.02, "integrator.dt0": dt, "integrator.dt_max": dt}
    )
    assert abs(r.analysis["distance_error"]) < 5e-3
    assert abs(r.analysis["stop_time_error"]) < 5e-3


def test_spring_pair_static_friction_criterion_both_sides():
    # docs/model.md §8.2: they come back only if 2 k u_max > mu_s q E. With k = 500 N/m, v0 = 5:
    # c = 0.1*1000/1000 = 0.1, u_max = -0.1 + sqrt(0.01 + 1.0472*25/1000) = 0.0902 m,
    # 2 k u_max = 90.2 N < mu_s q E = 200 N: they stay. With mu_s = mu_d = 0.05 (limit 50 N)
    # and c = 0.05: u_max = -0.05 + sqrt(0.0025 + 0.02618) = 0.1194 m, 2 k u_max = 119 N > 50 N.
    stay = run("spring-pair")
    assert stay.analysis["comes_back_exact"] is False and stay.analysis["came_back"] is False
    assert abs(stay.analysis["u_max_error"]) < 5e-3
    assert abs(stay.analysis["stop_time_error"]) < 1e-2
    back = run("spring-pair", **{"contact.friction_static": 0.05, "contact.friction_dynamic": 0.05})
    assert back.analysis["comes_back_exact"] is True and back.analysis["came_back"] is True
    assert abs(back.analysis["u_max_error"]) < 5e-3


# ---------------------------------------------------------------- failure 4: stacks


def test_three_sphere_stack_holds_under_strong_field():
    r = run("stack")
    assert r.status == "done"
    assert r.overlap["run_max_pair_overlap"] < 0.01
    assert r.overlap["final_max_pair_overlap"] < 0.01
    assert r.overlap["run_max_wall_penetration"] < 0.01
    assert r.steps["rejected"] == 0
    # nothing moves: the stack is at rest on the wall
    assert np.abs(r.velocities).max() < 1e-3


def test_single_pass_contacts_let_the_stack_sink():
    # The check can fail: one pass per step (the paper's pair-by-pair rule) cannot hold it.
    r = run("stack", **{"contact.solver": "single-pass"})
    assert r.overlap["run_max_pair_overlap"] > 0.01


# ---------------------------------------------------------------- gamma independence


@pytest.mark.parametrize("name", ["sliding", "wall-impact", "stack"])
def test_results_do_not_depend_on_gamma_below_one_percent(name):
    a = run(name, **{"contact.gamma": 0.01})
    b = run(name, **{"contact.gamma": 0.001})
    scale = np.abs(a.positions).max()
    assert np.abs(a.positions - b.positions).max() < 1e-3 * scale
