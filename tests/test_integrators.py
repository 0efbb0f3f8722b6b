"""Integrators and the step control against exact numerical behaviour (docs/model.md §4, 5, 8.3-8.5, 9)."""

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import solver

ROOT = Path(__file__).resolve().parents[1]
MASS = 2000.0 * 4.0 / 3.0 * math.pi * 0.05**3  # 1.0472 kg
OMEGA = 100.0 / MASS  # q |B| / m for q = 1 C, B = 100 T: 95.49 rad/s


def run(name, **overrides):
    return solver.run(solver.load_scene(name, overrides))


def pure_gyration(method, dt, steps, **extra):
    """One charge in B = (0, 0, 100) T, E = 0, v0 = (5, 0, 0): |v_perp| = 5 exactly."""
    return run(
        "gyration",
        **{
            "field.E": [0, 0, 0],
            "integrator.method": method,
            "integrator.dt0": dt,
            "integrator.dt_max": dt,
            "duration": steps * dt,
            **extra,
        },
    )


# ---------------------------------------------------------------- 8.4 head-on


@pytest.mark.parametrize("e", [0.2, 0.5, 1.0])
def test_head_on_exact_velocities_constant_restitution(e):
    # equal masses at +-1 m/s: u_i' = -e, u_j' = +e; energy lost (1 - e^2) mu (2)^2 / 2, mu = m/2
    r = run("head-on", **{"contact.law": "constant", "contact.restitution": e})
    a = r.analysis
    assert a["u_i"] == pytest.approx(-e, abs=1e-12)
    assert a["u_j"] == pytest.approx(e, abs=1e-12)
    assert a["momentum_error"] < 1e-14
    loss = (1 - e * e) * (MASS / 2) * 4 / 2
    assert a["energy_loss"] == pytest.approx(loss, abs=1e-12)
    # the ledger books the loss as contact work: no drift left
    assert r.ledger["dissipated"] == pytest.approx(loss, abs=1e-10)
    assert abs(r.ledger["drift"]) < 1e-10
    if e == 1.0:
        assert r.ledger["dissipated"] == pytest.approx(0.0, abs=1e-12)


def test_head_on_velocity_dependent_restitution():
    # closing speed 2 m/s: e = max(0.5 (1 - 2/10), 0.2) = 0.4; at 20 m/s closing e = e_min = 0.2
    slow = run("head-on")
    assert slow.analysis["restitution"] == pytest.approx(0.4)
    assert slow.analysis["u_j"] == pytest.approx(0.4, abs=1e-12)
    fast = run("head-on", **{"particles.velocities": [[10, 0, 0], [-10, 0, 0]], "duration": 0.05})
    assert fast.analysis["u_j"] == pytest.approx(0.2 * 10, abs=1e-10)


def test_wrong_restitution_is_detected():
    # The check can fail: a restitution 10 % off moves the rebound by 10 %.
    r = run("head-on", **{"contact.law": "constant", "contact.restitution": 0.55})
    assert abs(r.analysis["u_j"] - 0.5) > 0.04


def test_momentum_conserved_by_many_contacts():
    # 27 spheres on a lattice with random velocities, no wall or field: only contacts and the
    # near-field law act, both equal and opposite, so total momentum must stay to round-off.
    rng = np.random.default_rng(3)
    grid = np.array([[i, j, k] for i in range(3) for j in range(3) for k in range(3)], float) * 0.12
    vel = rng.normal(scale=3.0, size=grid.shape)
    r = run(
        "head-on",
        **{
            "particles.positions": grid.tolist(),
            "particles.velocities": vel.tolist(),
            "duration": 0.2,
            "analysis": "none",
            "output.trace": [],
        },
    )
    assert r.steps["impacts"] >= 3
    p0 = MASS * vel.sum(axis=0)
    p1 = (r.masses[:, None] * r.velocities).sum(axis=0)
    assert np.abs(p1 - p0).max() < 1e-12 * MASS * np.abs(vel).sum()


# ---------------------------------------------------------------- 8.5 known numerical behaviour


def perp_speed(result):
    tr = result.traces[0]
    return np.hypot(tr[:, 4], tr[:, 5])


def test_trapezoid_keeps_perpendicular_speed_to_round_off():
    r = pure_gyration("fixed-phi", 0.01, 50, **{"integrator.tol": 1e-15})
    assert np.abs(perp_speed(r) / 5.0 - 1.0).max() < 1e-13


def test_boris_keeps_perpendicular_speed_exactly_even_at_large_steps():
    r = pure_gyration("boris", 0.05, 40)  # omega dt = 4.8
    assert np.abs(perp_speed(r) / 5.0 - 1.0).max() < 1e-14


def test_boris_keeps_speed_in_the_drift_frame_with_e_not_perpendicular_to_b():
    # E = (100, 0, 30), B = (0, 0, 100): v_d = E x B / |B|^2 = (0, -1, 0) m/s; E along B
    # accelerates v_z only. The standard pusher (half kick, one rotation, half kick) is the
    # implicit midpoint rule for v in uniform fields: |v_perp - v_d| is exact at any step.
    # (The former kick/half-rotate/drift/half-rotate/kick splitting changed it by 2.5 % at
    # omega dt = 0.49.)
    dt = 0.5 / OMEGA
    r = run("gyration", **{"integrator.method": "boris", "integrator.dt0": dt, "duration": 60 * dt})
    v = r.traces[0][:, 4:7]
    u = np.hypot(v[:, 0] - 0.0, v[:, 1] + 1.0)
    assert np.abs(u / u[0] - 1.0).max() < 1e-13
    # and v_z grows exactly by q E_z dt / m per step
    np.testing.assert_allclose(np.diff(v[:, 2]), 30.0 * dt / MASS, rtol=1e-12)


def test_boris_orbit_is_second_order_against_the_closed_form():
    errors = []
    for dt in (4e-4, 2e-4):
        r = run("gyration", **{"integrator.method": "boris", "integrator.dt0": dt})
        errors.append(r.analysis["position_error_max"])
    assert math.log2(errors[0] / errors[1]) == pytest.approx(2.0, abs=0.15)


def test_forward_euler_amplifies_by_sqrt_one_plus_omega_dt_squared():
    dt = 0.002
    s = perp_speed(pure_gyration("euler", dt, 10))
    factor = math.sqrt(1.0 + (OMEGA * dt) ** 2)
    np.testing.assert_allclose(s[1:] / s[:-1], factor, rtol=1e-12)


def test_backward_euler_damps_by_sqrt_one_plus_omega_dt_squared():
    dt = 0.002  # phi omega dt = 0.19 < 1: the iteration contracts
    s = perp_speed(pure_gyration("fixed-phi", dt, 10, **{"integrator.phi": 1.0, "integrator.tol": 1e-15}))
    factor = math.sqrt(1.0 + (OMEGA * dt) ** 2)
    np.testing.assert_allclose(s[:-1] / s[1:], factor, rtol=1e-11)


def test_step_control_rescues_a_step_where_the_fixed_point_diverges():
    # omega dt0 = 5 > 1/phi = 2: the iteration diverges; the adaptive control must cut dt.
    dt0 = 5.0 / OMEGA
    r = run("gyration", **{"integrator.dt0": dt0, "integrator.dt_max": dt0, "duration": 0.3})
    assert r.status == "done", r.message
    assert r.steps["rejected"] >= 1
    assert r.steps["dt_min"] * OMEGA < 2.0
    # |v_perp| is kept up to the iteration's error floor (TOL = 1e-3 per step), not garbage
    assert r.analysis["v_perp_relative_change"] < 5e-2


def test_fixed_step_implicit_iteration_fails_clearly_when_it_cannot_contract():
    dt0 = 5.0 / OMEGA
    r = run("gyration", **{"integrator.method": "fixed-phi", "integrator.dt0": dt0, "duration": 0.3})
    assert r.status == "failed" and not r.complete
    assert "did not converge" in r.message and "t = 0 s, step 1" in r.message


def test_explicit_euler_blow_up_is_reported():
    # Forward Euler on gyration grows |v| by sqrt(1 + (omega dt)^2) = 5.1 per step: it blows up.
    r = pure_gyration("euler", 5.0 / OMEGA, 400)
    assert r.status == "failed"
    assert "blew up" in r.message or "NaN" in r.message


# ---------------------------------------------------------------- 8.3 gyration


@pytest.mark.parametrize("method", ["fixed-phi", "boris"])
def test_gyration_3d_against_closed_form(method):
    # E = (100, 0, 30) not perpendicular to B: drift plus acceleration along B.
    r = run("gyration", **{"integrator.method": method, "integrator.dt0": 2e-5, "integrator.tol": 1e-14})
    assert r.analysis["position_error_relative"] < 1e-6


def test_gyration_error_is_second_order():
    errors = []
    for dt in (4e-4, 2e-4):
        r = run(
            "gyration", **{"integrator.method": "fixed-phi", "integrator.dt0": dt, "integrator.tol": 1e-14}
        )
        errors.append(r.analysis["position_error_max"])
    assert math.log2(errors[0] / errors[1]) == pytest.approx(2.0, abs=0.15)


def test_coarse_gyration_step_is_warned():
    r = run("gyration", **{"integrator.dt_max": 0.02, "integrator.dt0": 0.02, "integrator.method": "boris"})
    assert any("gyration" in w for w in r.warnings)


# ---------------------------------------------------------------- energy ledger (9)


def cluster(dt, method="fixed-phi", **extra):
    # 27 spheres far apart (no contacts, no wall, no field edge): near field and uniform E, B
    grid = np.array([[i, j, k] for i in range(3) for j in range(3) for k in range(3)], float) * 0.6
    return run(
        "head-on",
        **{
            "particles.positions": grid.tolist(),
            "particles.velocities": np.zeros_like(grid).tolist(),
            "near_field.alpha1": 0.5,
            "near_field.alpha2": 0.25,
            "field.E": [10.0, 0, 0],
            "field.B": [0, 0, 2.0],
            "integrator.method": method,
            "integrator.dt0": dt,
            "integrator.tol": 1e-14,
            "duration": 0.2,
            "analysis": "none",
            "output.trace": [],
            "output.ledger_every": 1,
            **extra,
        },
    )


def test_energy_ledger_balances_on_contact_free_cluster_at_second_order():
    drifts = [cluster(dt).ledger["drift_max"] for dt in (0.004, 0.002)]
    assert drifts[1] < drifts[0]
    assert math.log2(drifts[0] / drifts[1]) == pytest.approx(2.0, abs=0.3)
    assert cluster(0.002).ledger["dissipated"] == 0.0


def test_energy_ledger_first_order_for_backward_euler():
    drifts = [cluster(dt, **{"integrator.phi": 1.0}).ledger["drift_max"] for dt in (0.004, 0.002)]
    assert math.log2(drifts[0] / drifts[1]) == pytest.approx(1.0, abs=0.3)


# ---------------------------------------------------------------- all integrators, same contacts


@pytest.mark.parametrize("method", ["adaptive-phi", "fixed-phi", "euler", "verlet", "boris"])
def test_every_integrator_handles_contacts(method):
    r = run("wall-impact", **{"integrator.method": method})
    assert r.status == "done"
    assert abs(r.analysis["rebound_ratio_error"]) < 0.01
    assert r.analysis["max_penetration"] < 0.05
    s = run("sliding", **{"integrator.method": method})
    assert abs(s.analysis["distance_error"]) < (5e-3 if method != "euler" else 0.05)


def test_verlet_is_refused_with_a_magnetic_field():
    with pytest.raises(solver.SceneError, match="integrator.method"):
        solver.load_scene("gyration", {"integrator.method": "verlet"})


# ---------------------------------------------------------------- budgets, removal, snapshots


def test_step_budget_stops_with_timeout_and_keeps_state():
    r = run("sliding", **{"budget.max_steps": 5})
    assert r.status == "timeout" and r.steps["accepted"] == 5 and 0 < r.t < 0.1


def test_particles_leaving_the_window_are_removed_and_counted():
    r = run(
        "sliding",
        **{
            "particles.velocities": [[0, 300, 0]],
            "contact.friction_dynamic": 0.0,
            "contact.friction_static": 0.0,
            "duration": 0.03,
            "analysis": "none",
        },
    )
    assert r.fom["removed"] == 1 and r.fom["count"] == 0 and list(r.removed_ids) == [0]


def test_snapshots_every_n_steps():
    r = run("head-on", **{"output.snapshot_every": 10})
    assert len(r.snapshots) == r.steps["accepted"] // 10


def test_second_process_compiles_nothing():
    """With the on-disk cache warm, a new process loads every kernel instead of compiling."""
    code = (
        "import solver, numba\n"
        "for name in ('cluster-impact', 'gyration', 'spring-pair'):\n"
        "    o = {'duration': 0.003} if name == 'cluster-impact' else {}\n"
        "    if name == 'cluster-impact': o['particles.count'] = 30\n"
        "    solver.run(solver.load_scene(name, o))\n"
        "import solver.kernels.jit\n"
        "from numba.core.registry import CPUDispatcher\n"
        "import gc\n"
        "misses = sum(sum(d.stats.cache_misses.values()) for d in gc.get_objects()\n"
        "             if isinstance(d, CPUDispatcher) and d.__module__.startswith('solver'))\n"
        "hits = sum(sum(d.stats.cache_hits.values()) for d in gc.get_objects()\n"
        "           if isinstance(d, CPUDispatcher) and d.__module__.startswith('solver'))\n"
        "print(misses, hits)\n"
    )
    env = {**__import__("os").environ, "PYTHONPATH": str(ROOT)}
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, env=env, timeout=300)
    out = subprocess.run(
        [sys.executable, "-c", code], check=True, capture_output=True, text=True, env=env, timeout=300
    )
    misses, hits = map(int, out.stdout.split())
    assert misses == 0 and hits > 10
