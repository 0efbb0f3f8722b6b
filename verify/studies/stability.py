"""Largest stable step against stiffness, for every integrator [docs/model.md §4, 5, 8.5].

Three linear problems, each with a stiffness x = (rate) * dt:

* gyration: one charge in B = (0, 0, 100) T, x = |omega| dt (omega = q|B|/m);
* spring: two particles joined by k (d - L0) n_ij, no wall or field, x = W dt with
  W = sqrt(2k/m) (dt = 1 ms, k varied);
* wall penalty: one particle pressed into the wall by qE against a *linear* penalty
  K delta (penalty_exponent = 1, contacts off), x = W dt with W = sqrt(K/m) (dt = 1 ms,
  K varied, E set so the rest penetration is 0.01 m).

For each method the one-step map of the (linear) problem is measured from two solver
runs of one step (two independent initial perturbations) and its spectral radius rho
is the amplification per step: stable iff rho <= 1 + 1e-9. The fixed-phi runs iterate
to tol 1e-13 with up to 3000 sweeps, so a failure is the fixed-point iteration not
contracting (it contracts for x < 1/phi), not a lack of sweeps. Theory (dashed in the
chart): forward Euler rho = sqrt(1 + x^2) (never stable), backward Euler 1/sqrt(1 +
x^2), trapezoid 1, Verlet/Boris on an oscillator 1 up to x = 2, Boris on gyration 1 at
every x. The adaptive phi-rule is then run with dt_max far past the iteration limit to
show that its step control keeps it working (steps accepted where the iteration
contracts).
"""

from __future__ import annotations

import math

import numpy as np

from .. import exact
from ..common import MASS, plain, run_scene

METHODS = {
    "phi=1/2": ({"integrator.method": "fixed-phi", "integrator.phi": 0.5}, "phi05", 0.5),
    "phi=1": ({"integrator.method": "fixed-phi", "integrator.phi": 1.0}, "phi1", 1.0),
    "phi=0 (euler)": ({"integrator.method": "euler"}, "phi0", 0.0),
    "verlet": ({"integrator.method": "verlet"}, "verlet", 0.0),
    "boris": ({"integrator.method": "boris"}, "boris", 0.0),
}
ITERATE = {"integrator.tol": 1e-13, "integrator.max_iterations": 3000}
STABLE = 1.0 + 1e-9
DT = 1e-3
A = 0.05


def _gyration(x: float, method: dict, v: list) -> tuple:
    omega = 100.0 / MASS
    dt = x / omega
    s = {
        "field.E": [0, 0, 0],
        "field.B": [0, 0, 100.0],
        "particles.velocities": [v],
        "integrator.dt0": dt,
        "integrator.dt_max": dt,
        "duration": dt,
        **ITERATE,
        **method,
    }
    return "gyration", s


def _spring_k(x: float) -> float:
    return 0.5 * MASS * (x / DT) ** 2


def _spring(x: float, method: dict, state: tuple) -> tuple:
    du, dv = state
    L0 = 0.5
    s = {
        "particles.positions": [[0, -(0.5 * L0 + du), 0], [0, 0.5 * L0 + du, 0]],
        "particles.velocities": [[0, -dv, 0], [0, dv, 0]],
        "spring.stiffness": _spring_k(x),
        "spring.rest_length": L0,
        "field": None,
        "wall": None,
        "contact": None,
        "analysis": "none",
        "integrator.dt0": DT,
        "integrator.dt_max": DT,
        "duration": DT,
        "output.trace": [0, 1],
        **ITERATE,
        **method,
    }
    return "spring-pair", s


def _penalty_K(x: float) -> float:
    return MASS * (x / DT) ** 2


def _penalty(x: float, method: dict, state: tuple) -> tuple:
    K = _penalty_K(x)
    rest = 0.01
    dx, dv = state
    s = {
        "particles.positions": [[6.0 - A + rest + dx, 0, 0]],
        "particles.velocities": [[dv, 0, 0]],
        "field.E": [K * rest, 0, 0],
        "wall.penalty_exponent": 1.0,
        "wall.penalty_stiffness": K,
        "contact": None,
        "analysis": "none",
        "integrator.dt0": DT,
        "integrator.dt_max": DT,
        "duration": DT,
        **ITERATE,
        **method,
    }
    return "sliding", s


def one_step_map(problem: str, x: float, method: dict) -> tuple[np.ndarray | None, str]:
    """The 2 x 2 matrix of one step on the problem's scaled state, or (None, why)."""
    cols = []
    if problem == "gyration":
        starts = ([5.0, 0.0, 0.0], [0.0, 5.0, 0.0])
        for v in starts:
            base, s = _gyration(x, method, v)
            try:
                res = run_scene(base, s)
            except Exception as exc:  # refused scene (Verlet with B)
                return None, f"refused: {exc}"
            if res.status != "done":
                return None, res.message
            cols.append(res.velocities[0, :2] / 5.0)
        return np.array(cols).T, ""
    W = x / DT
    delta = 1e-3 if problem == "spring" else 1e-5
    for state in ((delta, 0.0), (0.0, W * delta)):
        base, s = (_spring if problem == "spring" else _penalty)(x, method, state)
        res = run_scene(base, s)
        if res.status != "done":
            return None, res.message
        if problem == "spring":
            u = 0.5 * (float(np.linalg.norm(res.positions[1] - res.positions[0])) - 0.5)
            du = 0.5 * float(res.velocities[1, 1] - res.velocities[0, 1])
        else:
            u = float(res.positions[0, 0] - (6.0 - A + 0.01))
            du = float(res.velocities[0, 0])
        cols.append(np.array([u, du / W]) / delta)
    return np.array(cols).T, ""


def spectral_radius(problem: str, x: float, method: dict) -> tuple[float, str]:
    M, why = one_step_map(problem, x, method)
    if M is None:
        return math.nan, why
    return float(np.max(np.abs(np.linalg.eigvals(M)))), ""


def _stable(problem, x, method) -> bool:
    rho, _ = spectral_radius(problem, x, method)
    return bool(np.isfinite(rho) and rho <= STABLE)


def largest_stable(problem: str, method: dict, grid: np.ndarray, rhos: list) -> float | None:
    """The stability boundary in x: bisection between the last stable and first unstable grid point."""
    ok = [np.isfinite(r) and r <= STABLE for r in rhos]
    if not ok[0]:
        return 0.0
    if all(ok):
        return None  # stable over the whole grid
    k = ok.index(False)
    lo, hi = float(grid[k - 1]), float(grid[k])
    for _ in range(18):
        mid = math.sqrt(lo * hi)
        if _stable(problem, mid, method):
            lo = mid
        else:
            hi = mid
    return lo


def adaptive_rescue(problem: str, x: float) -> dict:
    """adaptive-phi with dt_max = x / rate over 100 dt_max: status, median x, rejections, drift."""
    if problem == "gyration":
        base, s = _gyration(x, {}, [5.0, 0.0, 0.0])
        rate = 100.0 / MASS
        s.update(
            {
                "integrator.dt0": x / rate,
                "integrator.dt_max": x / rate,
                "duration": 100 * x / rate,
                "integrator.tol": 1e-3,
                "integrator.max_iterations": 50,
            }
        )
    else:
        base, s = (_spring if problem == "spring" else _penalty)(
            x, {}, (1e-3 if problem == "spring" else 1e-5, 0)
        )
        rate = x / DT
        s.update(
            {
                "duration": 100 * DT,
                "integrator.tol": 1e-3,
                "integrator.max_iterations": 50,
                "output.ledger_every": 1,
            }
        )
    s["integrator.method"] = "adaptive-phi"
    res = run_scene(base, s)
    out = {
        "x_max": x,
        "status": res.status,
        "accepted": res.steps["accepted"],
        "rejected": res.steps["rejected"],
        "x_median": rate * res.steps["dt_median"],
        "x_min": rate * res.steps["dt_min"],
        "energy_drift_relative": res.ledger["drift_relative"],
        "message": res.message,
    }
    if problem == "gyration" and res.traces:
        tr = res.traces[0]
        out["v_perp_change"] = float(np.max(np.abs(np.hypot(tr[:, 4], tr[:, 5]) / 5.0 - 1.0)))
    return out


def run(quick: bool = True) -> dict:
    grid = np.geomspace(0.05, 20.0, 22 if quick else 45)
    out = {"grid": grid.tolist(), "stable_if": f"rho <= {STABLE}", "problems": {}}
    for problem in ("gyration", "spring", "penalty"):
        prob = {"methods": {}}
        for label, (method, key, phi) in METHODS.items():
            if problem == "gyration" and key == "verlet":
                prob["methods"][label] = {"applies": False, "why": "Verlet needs B = 0"}
                continue
            rhos, fails = [], []
            for x in grid:
                rho, why = spectral_radius(problem, float(x), method)
                rhos.append(rho)
                fails.append(why)
            theory_problem = "gyration" if problem == "gyration" else "oscillator"
            entry = {
                "applies": True,
                "rho": rhos,
                "failed": [bool(f) for f in fails],
                "first_failure": next((f for f in fails if f), ""),
                "theory": [exact.spectral_radius(key, float(x), theory_problem) for x in grid],
                "largest_stable": largest_stable(problem, method, grid, rhos),
            }
            if phi > 0.0:
                entry["iteration_limit_theory"] = exact.iteration_limit(phi)
                failed_x = [float(x) for x, f in zip(grid, fails, strict=True) if f]
                entry["first_iteration_failure"] = failed_x[0] if failed_x else None
            if key in ("phi0", "verlet", "boris"):
                entry["blow_up_theory"] = (
                    0.0 if key == "phi0" else (math.inf if problem == "gyration" else 2.0)
                )
            prob["methods"][label] = entry
        prob["adaptive"] = [
            adaptive_rescue(problem, x) for x in ((2.5, 5.0, 10.0) if quick else (1.5, 2.5, 5.0, 10.0, 20.0))
        ]
        out["problems"][problem] = prob
    # what the default (nonlinear) penalty would mean if it carried a load alone
    K, beta = 1e8, 2.0
    out["default_penalty"] = {}
    for E in (1e3, 1e4):
        delta = (E / K) ** (1.0 / beta)
        k_eff = beta * K * delta ** (beta - 1.0)
        out["default_penalty"][f"E={E:g}"] = {
            "rest_penetration_radii": delta / A,
            "effective_stiffness": k_eff,
            "W_dt_max": math.sqrt(k_eff / MASS) * 2.5e-3,
        }
    return plain(out)
