"""The verification package: the quick report end to end, and that its checks can fail.

The quick report (``python -m verify report --out DIR --quick``, about a minute) must
run, write index.html, report.md, results.json and the charts; every row must pass
except the ones listed in KNOWN_SOLVER_FAILURES (solver bugs found by the report and
reported to the solver's owners: when one is fixed its entry must be removed, which
this test enforces); observed orders must be within 0.15 of the expected ones. A
deliberately wrong solver setting must make the matching case fail.
"""

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from verify import exact
from verify.cases import collisions, sliding
from verify.common import stop_time

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}

#: failing rows (by name prefix) caused by solver bugs, with what is wrong
KNOWN_SOLVER_FAILURES: dict[str, str] = {}


def _known(name: str) -> bool:
    return any(name.startswith(p) for p in KNOWN_SOLVER_FAILURES)


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("verify_quick")
    proc = subprocess.run(
        [sys.executable, "-m", "verify", "report", "--out", str(out), "--quick"],
        capture_output=True,
        text=True,
        env=ENV,
        cwd=ROOT,
        timeout=1800,
    )
    return out, proc


def test_quick_report_writes_everything(quick):
    out, proc = quick
    assert proc.returncode in (0, 1), proc.stderr[-2000:]
    for name in ("index.html", "report.md", "results.json"):
        assert (out / name).stat().st_size > 1000
    results = json.loads((out / "results.json").read_text())
    for chart in results["charts"]:
        assert (out / chart["file"]).stat().st_size > 5000, chart
        assert chart["reading"]
        assert chart["file"] in (out / "index.html").read_text()
    # a hang guard, not a speed test: about 4 minutes on 2 idle cores (the cluster_ensemble
    # case runs the quick reference study, ~20 ensembles of 16 runs)
    assert results["summary"]["seconds"] < 1500
    assert "rows passed" in proc.stdout
    again = subprocess.run(
        [sys.executable, "-m", "verify", "render", "--out", str(out)],
        capture_output=True,
        text=True,
        env=ENV,
        cwd=ROOT,
        timeout=300,
    )
    assert again.returncode == proc.returncode, again.stderr[-2000:]


def test_quick_report_cases_pass_except_known_solver_bugs(quick):
    out, proc = quick
    results = json.loads((out / "results.json").read_text())
    cases = results["cases"]
    assert len(cases) > 100
    for r in cases:
        for key in ("name", "expected", "measured", "error", "tolerance", "passed"):
            assert key in r, (key, r["name"])
    unexpected = [r["name"] for r in cases if not r["passed"] and not _known(r["name"])]
    assert not unexpected, unexpected
    fixed = [
        p
        for p in KNOWN_SOLVER_FAILURES
        if not any(r["name"].startswith(p) and not r["passed"] for r in cases)
    ]
    assert not fixed, f"these solver bugs are fixed: remove them from KNOWN_SOLVER_FAILURES: {fixed}"
    assert proc.returncode == (0 if all(r["passed"] for r in cases) else 1)
    # a limitation counts as passed only with its three conditions
    for r in cases:
        if r["verdict"] == "expected limitation":
            assert r["passed"] and r["warning_fired"] and r["error_at_recommended_dt"] <= r["tolerance"]
            assert r["error"] > r["tolerance"]


def test_quick_report_observed_orders(quick):
    out, _ = quick
    results = json.loads((out / "results.json").read_text())
    smooth = results["studies"]["convergence"]["smooth"]["methods"]
    assert set(smooth) == {"phi=1/2", "phi=0 (euler)", "phi=1", "verlet", "boris"}
    for label, m in smooth.items():
        assert abs(m["order"]["fit"] - m["expected"]) <= 0.15, (label, m["order"])
    assert all(ref["confirmed"] for ref in results["studies"]["convergence"]["smooth"]["references"].values())
    orders = [r for r in results["cases"] if "observed order" in r["name"] or "drift order" in r["name"]]
    assert len(orders) >= 9
    for r in orders:
        assert abs(r["measured"] - r["expected"]) <= 0.15, r["name"]
    coll = results["studies"]["convergence"]["collisions"]["methods"]
    assert all(m["order"]["fit"] is not None and m["order"]["fit"] > 0.5 for m in coll.values())


# ---------------------------------------------------------------- the checks can fail


def _failed(rows, contains):
    return [r for r in rows if contains in r["name"] and not r["passed"]]


def test_wrong_dynamic_friction_fails_sliding():
    cr = sliding.run(quick=True, overrides={"contact.friction_dynamic": 0.09})  # 10 % off
    assert _failed(cr.rows, "E=1000 v0=5: stop distance")
    assert _failed(cr.rows, "E=100 v0=5: stop time")


def test_friction_disabled_fails_sliding():
    cr = sliding.run(quick=True, overrides={"contact.friction_dynamic": 0.0, "contact.friction_static": 0.0})
    assert len(_failed(cr.rows, "stop distance")) == 6


def test_wrong_restitution_fails_collisions():
    cr = collisions.run(quick=True, overrides={"contact.restitution": 0.55})  # e0 10 % off
    assert _failed(cr.rows, "head-on dv=2 m/s: restitution")
    assert _failed(cr.rows, "constant e=0.5: u_j'")
    assert not _failed(cr.rows, "momentum")  # momentum is still conserved


def test_cli_set_makes_the_report_fail_and_bad_arguments_exit_2(tmp_path):
    cmd = [
        sys.executable,
        "-m",
        "verify",
        "report",
        "--out",
        str(tmp_path / "r"),
        "--only",
        "collisions",
        "--no-studies",
    ]
    ok = subprocess.run(cmd, capture_output=True, text=True, env=ENV, cwd=ROOT, timeout=300)
    assert ok.returncode == 0, ok.stdout[-2000:]
    bad = subprocess.run(
        cmd + ["--set", "contact.restitution=0.55"],
        capture_output=True,
        text=True,
        env=ENV,
        cwd=ROOT,
        timeout=300,
    )
    assert bad.returncode == 1 and "FAILED head-on" in bad.stdout
    for args in (
        ["report"],
        ["report", "--out", str(tmp_path), "--only", "nosuch"],
        ["nosuch"],
        ["report", "--out", str(tmp_path), "--set", "nokey"],
    ):
        p = subprocess.run(
            [sys.executable, "-m", "verify", *args],
            capture_output=True,
            text=True,
            env=ENV,
            cwd=ROOT,
            timeout=120,
        )
        assert p.returncode == 2, (args, p.stderr)
        assert len(p.stderr.strip().splitlines()) == 1, p.stderr


# ---------------------------------------------------------------- closed forms and measurements


def test_oblique_impact_by_hand():
    # c = 2, e = 0.4, mu_s = 0.2: stick iff w <= 0.2 * 1.4 * 2 = 0.56 m/s
    wall = exact.oblique_impact(1.0, math.inf, 2.0, 0.5, 0.4, 0.2, 0.1)
    assert wall["regime"] == "stick" and wall["dw_i"] == pytest.approx(-0.5)
    slip = exact.oblique_impact(1.0, math.inf, 2.0, 1.0, 0.4, 0.2, 0.1)
    assert slip["regime"] == "slip" and slip["dw_i"] == pytest.approx(-0.1 * 1.4 * 2.0)
    pair = exact.oblique_impact(1.0, 1.0, 2.0, 1.12, 0.4, 0.2, 0.1)
    assert (
        pair["regime"] == "slip"
        and pair["dw_i"] == pytest.approx(-0.14)
        and pair["dw_j"] == pytest.approx(0.14)
    )


def test_theoretical_spectral_radii():
    assert exact.spectral_radius("phi0", 1.0, "gyration") == pytest.approx(math.sqrt(2))
    assert exact.spectral_radius("phi1", 1.0, "oscillator") == pytest.approx(1 / math.sqrt(2))
    assert exact.spectral_radius("verlet", 1.99, "oscillator") == 1.0
    assert exact.spectral_radius("verlet", 2.5, "oscillator") > 1.0
    assert exact.spectral_radius("boris", 50.0, "gyration") == 1.0
    assert exact.iteration_limit(0.5) == 2.0


def test_stop_time_estimator_is_exact_for_constant_deceleration():
    t = [0.0, 0.1, 0.2, 0.3]
    v = [1.0, 0.6, 0.2, 0.0]  # decelerating at 4 m/s^2: stops at 0.25 s, the last sample is stuck
    assert stop_time(t, v, 1.0) == pytest.approx(0.25)


def test_chain_impact_two_spheres():
    # two spheres: the wall reverses the first (e_min = 0.2 at 50 m/s), then the pair collides
    out = exact.chain_impact(2, 0.025, 50.0, 0.05, lambda dv: exact.restitution(dv, 0.5, 0.2, 10.0))
    assert out["events"] >= 3
    assert all(v < 0 for v in out["velocities"])


def test_merge_keeps_the_cases_not_run_again(tmp_path):
    from verify.report import build

    quiet = lambda s: None  # noqa: E731
    first = build(tmp_path, quick=True, only=["spring_pair", "stack"], studies=False, log=quiet)
    assert {g["name"] for g in first["groups"]} == {"spring_pair", "stack"}
    again = build(tmp_path, quick=True, only=["stack"], studies=False, log=quiet, merge=True)
    assert [g["name"] for g in again["groups"]] == ["spring_pair", "stack"]  # the report's order
    assert again["summary"]["rows"] == first["summary"]["rows"]
    assert again["meta"]["merged"][-1]["kept"] == ["spring_pair"]
    reread = json.loads((tmp_path / "results.json").read_text())
    assert {r["case"] for r in reread["cases"]} == {"spring_pair", "stack"}
    assert "kept from the run of" in (tmp_path / "report.md").read_text()
    # without --merge the report holds only what ran
    alone = build(tmp_path, quick=True, only=["stack"], studies=False, log=quiet)
    assert [g["name"] for g in alone["groups"]] == ["stack"]
    # a report of another size or other settings is not merged into
    with pytest.raises(ValueError, match="--merge"):
        build(tmp_path, quick=False, only=["stack"], studies=False, log=quiet, merge=True)
    proc = subprocess.run(
        [sys.executable, "-m", "verify", "report", "--out", str(tmp_path), "--only", "stack", "--merge"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 2 and "--merge" in proc.stderr and proc.stderr.count("\n") == 1
