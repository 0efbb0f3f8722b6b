"""Blow-up detection (solver/health.py): ordinary runs pass with a wide margin, blow-ups
end 'failed' with the reason; run warnings reach Python's warnings; memory checks."""

from __future__ import annotations

import os
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

import solver
from solver import health
from solver.health import SolverWarning
from solver.scene import SceneError, load_scene, load_setting, preset_names, setting_names

ROOT = Path(__file__).resolve().parents[1]
FAST = [n for n in preset_names() if not n.startswith("cluster-impact")]
#: the measured ordinary values stay below limit / MARGIN (the module docstring's table)
MARGIN = 20.0


def run_quietly(scene):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SolverWarning)
        return solver.run(scene)


def assert_ordinary(result) -> None:
    assert result.status == "done", result.message
    m = health.measures(result)
    limit = (
        health.DRIFT_LIMIT_FIRST_ORDER
        if result.scene.integrator.method in health.FIRST_ORDER_METHODS
        else health.DRIFT_LIMIT
    )
    assert m["drift"] < limit / MARGIN, m
    assert m["penetration"] < health.PENETRATION_LIMIT / MARGIN * 2, m  # paper-literal: up to 1.1 radii
    assert m["kinetic"] < health.ENERGY_LIMIT / MARGIN, m
    assert health.diverged(result) is None


@pytest.mark.parametrize("name", FAST)
@pytest.mark.parametrize("method", [None, "fixed-phi", "euler", "verlet", "boris"])
def test_presets_with_every_integrator_are_not_flagged(name, method):
    try:
        scene = load_scene(name, {} if method is None else {"integrator.method": method})
    except SceneError:
        pytest.skip("the scene does not allow this integrator")
    assert_ordinary(run_quietly(scene))


@pytest.mark.parametrize("name", FAST)
@pytest.mark.parametrize("setting", setting_names())
def test_presets_with_every_named_setting_are_not_flagged(name, setting):
    try:
        scene = load_scene(name, load_setting(setting))
    except SceneError:
        pytest.skip("the scene does not allow this setting")
    assert_ordinary(run_quietly(scene))


@pytest.mark.parametrize("E", [0.0, 1000.0, 1e4])
@pytest.mark.parametrize("setting", [None, "paper-literal"])
def test_cluster_impact_is_not_flagged(E, setting):
    # a 200-particle droplet for 0.3 s (the full scene is measured in the docstring's table)
    over = {"field.E": [E, 0.0, 0.0], "particles.count": 200, "particles.sphere_radius": 0.6, "duration": 0.3}
    if setting:
        over.update(load_setting(setting))
    assert_ordinary(run_quietly(load_scene("cluster-impact", over)))


def test_stiff_spring_with_euler_blows_up_and_fails():
    r = run_quietly(
        load_scene(
            "spring-pair", {"integrator.method": "euler", "integrator.dt0": 0.01, "spring.stiffness": 1e7}
        )
    )
    assert r.status == "failed" and not r.complete
    assert r.message.startswith("diverged: the energy ledger drifted") and "euler" in r.message
    assert health.measures(r)["drift"] > 1e6


def test_huge_near_field_blows_up_and_fails():
    r = run_quietly(
        load_scene(
            "cluster-impact",
            {
                "near_field.alpha1": 1e12,
                "particles.count": 40,
                "particles.sphere_radius": 0.4,
                "duration": 0.04,
            },
        )
    )
    assert r.status == "failed" and not r.complete
    assert r.message.startswith("diverged: particles went") and "radii into the wall" in r.message
    m = health.measures(r)
    assert m["penetration"] > 100 * health.PENETRATION_LIMIT and m["drift"] > health.DRIFT_LIMIT


def test_kinetic_energy_beyond_the_scene_is_flagged():
    r = run_quietly(load_scene("head-on"))
    assert health.diverged(r) is None
    r.velocities = r.velocities * 100.0  # 10^4 times the energy: no scene supplies that
    assert "speeds beyond the scene's energy" in health.diverged(r)


def test_cli_reports_a_blow_up_as_failed_with_exit_1(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "solver",
            "run",
            "spring-pair",
            "--set",
            'integrator.method="euler"',
            "--set",
            "integrator.dt0=0.01",
            "--set",
            "spring.stiffness=1e7",
            "--out",
            "b.h5",
        ],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 1, proc.stderr
    errors = [line for line in proc.stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and "run failed: diverged" in errors[0] and "Traceback" not in proc.stderr
    from solver.io import read_result

    data = read_result(tmp_path / "b.h5")
    assert data["status"] == "failed" and data["complete"] is False


def test_run_warnings_go_through_python_warnings():
    scene = load_scene("gyration", {"integrator.dt_max": 0.02, "integrator.dt0": 0.001, "duration": 0.1})
    with pytest.warns(SolverWarning, match="coarse step: gyration") as caught:
        r = solver.run(scene)
    assert [str(w.message) for w in caught if issubclass(w.category, SolverWarning)] == r.warnings
    assert caught[0].filename == __file__  # points at the caller of solver.run


def test_cli_prints_each_warning_once(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "solver",
            "run",
            "gyration",
            "--set",
            "integrator.dt_max=0.02",
            "--set",
            "duration=0.1",
            "--quiet",
        ],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.count("coarse step: gyration") == 1 and "SolverWarning" not in proc.stderr


def test_memory_check():
    assert health.memory_problem(1000, available=2**34) is None
    problem = health.memory_problem(10**9, available=2**30)
    assert (
        problem.startswith("scene key 'particles.count' = 1000000000: needs about")
        and "allowed: at most" in problem
    )
    assert health.available_memory() > 0
