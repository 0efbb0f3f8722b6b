"""Scaling of the near-field force evaluation: direct sum against the tree [docs/model.md §2.6].

``python -m solver.bench_tree [--max-n N] [--json]`` (also part of ``python -m solver.bench``)
prints, for N = 10^3 ... 10^6 spheres of radius 0.05 placed by RSA at the reference packing
fraction (droplet radius (N/1000)^(1/3)):

* the opening angle theta that gives a median relative force error <= 1e-3 (the largest of
  0.9, 0.8, ... 0.1 that does; error from 256 sampled particles against the exact sum), with
  its median and 99th-percentile error;
* the time of one force evaluation by the tree at that theta and by the direct sum
  (measured up to ``--direct-max-n``, beyond that extrapolated as N^2 from the largest
  measured size and marked so), ns per particle, and the slopes of log t against log N;
* the crossover N where the tree becomes faster (log-log interpolation);
* REBOUND's tree gravity (``gravity = "tree"``, its ``opening_angle2``) on the same
  particles against this tree on the same law (gravity: alpha1 = 0, alpha2 = -1, no
  direct zone), each at the theta for a median error <= 1e-3 of its own: time and ratio.

Times are medians of repeats of the process's CPU time on one thread (numba set to one
thread; REBOUND's pip build is serial), which a loaded machine inflates far less than wall
time; still, quote ratios.
"""

from __future__ import annotations

import json
import math
import time

import numpy as np

from .kernels import near_field as nf
from .kernels import tree
from .state import random_sequential_addition

LAW = (0.5, 1.0, 0.25, 2.0)
RADIUS = 0.05
DIRECT_WITHIN = 4 * RADIUS
LEAF = 16
TARGET = 1e-3
THETAS = (0.9, 0.8, 0.7, 0.6, 0.5, 0.4, 0.3, 0.2, 0.1)
#: gravity in the pair law's form: F = +1/d^2 towards j (G = 1, unit masses), as REBOUND
GRAVITY = (0.0, 1.0, -1.0, 2.0)
SIZES = (1000, 3000, 10_000, 30_000, 100_000, 300_000, 1_000_000)


def positions(n: int, seed: int = 1) -> np.ndarray:
    """(3, n) RSA positions at the reference packing fraction."""
    P = random_sequential_addition(n, RADIUS, (n / 1000) ** (1 / 3), (0.0, 0.0, 0.0), seed, 10**9)
    return np.ascontiguousarray(P.T)


def _median_time(fn, repeats: int) -> float:
    """Median CPU seconds of this process per call (one thread everywhere, so CPU time is
    time on one core; unlike wall time it is not inflated by other jobs on a shared
    machine)."""
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.process_time()
        fn()
        times.append(time.process_time() - t0)
    return float(np.median(times))


def _errors(F: np.ndarray, exact: np.ndarray, idx: np.ndarray) -> tuple[float, float]:
    rel = np.linalg.norm(F[:, idx] - exact, axis=0) / np.linalg.norm(exact, axis=0)
    return float(np.median(rel)), float(np.percentile(rel, 99))


def _exact(R, idx, law):
    out = np.zeros((3, idx.size))
    tree.direct_forces_of(idx, R[0], R[1], R[2], *law, *out)
    return out


def _our_tree(R, law, theta, within):
    a1, b1, a2, b2 = law
    F = np.zeros_like(R)
    tree.tree_forces(R[0], R[1], R[2], a1, b1, a2, b2, theta, within, LEAF, *F)
    return F


def calibrate(evaluate, exact, idx) -> tuple[float, float, float]:
    """(theta, median, p99): the largest theta of THETAS whose median error <= TARGET."""
    found = None
    for theta in THETAS:
        median, p99 = _errors(evaluate(theta), exact, idx)
        found = (theta, median, p99)
        if median <= TARGET:
            break
    return found


class _Rebound:
    """REBOUND with unit masses at R and tree gravity; ``forces(theta)`` (3, N)."""

    def __init__(self, R: np.ndarray):
        import rebound

        self.sim = sim = rebound.Simulation()
        sim.G = 1.0
        sim.root_size = 2.0 * float(np.abs(R).max()) * 1.01 + 1.0
        sim.gravity = "tree"
        sim.integrator = "leapfrog"
        sim.dt = 0.0  # a step of zero length: the tree is built and gravity evaluated, nothing moves
        for x, y, z in R.T:
            sim.add(m=1.0, x=float(x), y=float(y), z=float(z))
        self.n = R.shape[1]
        self.version = rebound.__version__

    def evaluate(self, theta: float) -> None:
        self.sim.opening_angle2 = theta * theta
        self.sim.steps(1)

    def forces(self, theta: float) -> np.ndarray:
        self.evaluate(theta)
        return np.array([[p.ax, p.ay, p.az] for p in self.sim.particles]).T


def _slope(ns, ts) -> float | None:
    pts = [(math.log(n), math.log(t)) for n, t in zip(ns, ts, strict=True) if t and t > 0]
    if len(pts) < 2:
        return None
    x, y = np.array(pts).T
    return float(np.polyfit(x, y, 1)[0])


def crossover(rows: list[dict]) -> float | None:
    """N where the tree's time equals the direct sum's (log-log interpolation between the
    measured sizes that bracket it)."""
    measured = [r for r in rows if r["direct_measured"]]
    for a, b in zip(measured, measured[1:], strict=False):
        fa = math.log(a["tree_s"] / a["direct_s"])
        fb = math.log(b["tree_s"] / b["direct_s"])
        if fa >= 0.0 > fb:
            s = fa / (fa - fb)
            return float(math.exp(math.log(a["n"]) + s * (math.log(b["n"]) - math.log(a["n"]))))
    if measured and measured[0]["tree_s"] < measured[0]["direct_s"]:
        return float(measured[0]["n"])  # already faster at the smallest size
    return None


def scaling_benchmark(
    sizes=SIZES, direct_max_n: int = 100_000, rebound_max_n: int = 100_000, log=None
) -> dict:
    """The table of the module docstring; ``log`` gets one line per size as it is done."""
    from .kernels.jit import set_threads

    set_threads(1)
    rows = []
    for n in sizes:
        R = positions(n)
        rng = np.random.default_rng(0)
        idx = np.sort(rng.choice(n, size=min(256, n), replace=False)).astype(np.int64)
        exact = _exact(R, idx, LAW)
        theta, median, p99 = calibrate(lambda th, R=R: _our_tree(R, LAW, th, DIRECT_WITHIN), exact, idx)
        repeats = 5 if n <= 30_000 else (3 if n <= 300_000 else 1)
        tree_s = _median_time(lambda R=R, th=theta: _our_tree(R, LAW, th, DIRECT_WITHIN), repeats)
        row = {
            "n": n,
            "theta": theta,
            "error_median": median,
            "error_p99": p99,
            "tree_s": tree_s,
            "tree_ns_per_particle": tree_s / n * 1e9,
            "direct_measured": n <= direct_max_n,
        }
        if n <= direct_max_n:
            F = np.zeros_like(R)

            def direct(R=R, F=F):
                nf.near_field_b12(R[0], R[1], R[2], LAW[0], LAW[2], F[0], F[1], F[2])

            row["direct_s"] = _median_time(direct, repeats if n <= 30_000 else 1)
        if n <= rebound_max_n:
            g_exact = _exact(R, idx, GRAVITY)
            reb = _Rebound(R)
            t_reb, m_reb, p_reb = calibrate(reb.forces, g_exact, idx)
            t_our, m_our, p_our = calibrate(lambda th, R=R: _our_tree(R, GRAVITY, th, 0.0), g_exact, idx)
            reb_s = _median_time(lambda th=t_reb, reb=reb: reb.evaluate(th), repeats)
            our_s = _median_time(lambda R=R, th=t_our: _our_tree(R, GRAVITY, th, 0.0), repeats)
            row["gravity"] = {
                "rebound_version": reb.version,
                "rebound_theta": t_reb,
                "rebound_error_median": m_reb,
                "rebound_error_p99": p_reb,
                "rebound_s": reb_s,
                "solver_theta": t_our,
                "solver_error_median": m_our,
                "solver_error_p99": p_our,
                "solver_s": our_s,
                "rebound_over_solver": reb_s / our_s,
            }
            del reb
        rows.append(row)
        if log:
            log(_line(row))
    measured = [r for r in rows if r["direct_measured"]]
    if measured:
        last = measured[-1]
        for r in rows:
            if not r["direct_measured"]:
                r["direct_s"] = last["direct_s"] * (r["n"] / last["n"]) ** 2  # extrapolated
    big = [r for r in rows if r["n"] >= 10_000]
    at_1e5 = next((r for r in rows if r["n"] == 100_000), None)
    return {
        "unit": "seconds per force evaluation, one thread; theta for a median relative error <= 1e-3",
        "law": {"alpha1": LAW[0], "beta1": LAW[1], "alpha2": LAW[2], "beta2": LAW[3]},
        "direct_within_m": DIRECT_WITHIN,
        "leaf_size": LEAF,
        "rows": rows,
        "tree_slope": _slope([r["n"] for r in big], [r["tree_s"] for r in big]),
        "direct_slope": _slope([r["n"] for r in measured], [r["direct_s"] for r in measured]),
        "tree_crossover_n": crossover(rows),
        "tree_ns_per_particle_1e5": at_1e5["tree_ns_per_particle"] if at_1e5 else None,
        "tree_over_direct_1e5": at_1e5["tree_s"] / at_1e5["direct_s"] if at_1e5 else None,
    }


def _line(r: dict) -> str:
    direct = f"{r['direct_s']:9.4g} s" if "direct_s" in r else "        -  "
    text = (
        f"N = {r['n']:>8}: theta {r['theta']:.1f} (median {r['error_median']:.1e}, p99 "
        f"{r['error_p99']:.1e})  tree {r['tree_s']:9.4g} s ({r['tree_ns_per_particle']:6.0f} ns/particle)"
        f"  direct {direct}"
    )
    g = r.get("gravity")
    if g:
        text += (
            f"  | gravity: REBOUND tree {g['rebound_s']:.4g} s (theta {g['rebound_theta']:.1f}), solver "
            f"{g['solver_s']:.4g} s (theta {g['solver_theta']:.1f}): {g['rebound_over_solver']:.1f}x"
        )
    return text


def _num(value) -> str:
    """A slope or similar figure, or "-" where there were too few sizes to measure it."""
    return "-" if value is None else f"{value:.2f}"


def table(res: dict) -> list[str]:
    """The result as text lines (the README's table)."""
    lines = [
        "| N | theta (median / p99 error) | tree s | tree ns/particle | direct s "
        "| REBOUND tree s (gravity) | REBOUND / tree |",
        "|---:|---|---:|---:|---:|---:|---:|",
    ]
    for r in res["rows"]:
        d = f"{r['direct_s']:.3g}" + ("" if r["direct_measured"] else " (N^2 extrapolated)")
        g = r.get("gravity")
        reb = f"{g['rebound_s']:.3g} (theta {g['rebound_theta']:.1f})" if g else "-"
        ratio = f"{g['rebound_over_solver']:.1f}x" if g else "-"
        lines.append(
            f"| {r['n']:,} | {r['theta']:.1f} ({r['error_median']:.1e} / {r['error_p99']:.1e}) | "
            f"{r['tree_s']:.3g} | {r['tree_ns_per_particle']:.0f} | {d} | {reb} | {ratio} |"
        )
    return lines


def main(argv: list[str] | None = None) -> int:
    import argparse

    p = argparse.ArgumentParser(prog="python -m solver.bench_tree", description=__doc__.splitlines()[0])
    p.add_argument("--max-n", type=int, default=1_000_000, help="largest N (default 10^6)")
    p.add_argument("--direct-max-n", type=int, default=100_000, help="largest N timed directly")
    p.add_argument("--rebound-max-n", type=int, default=100_000, help="largest N run with REBOUND")
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    sizes = tuple(n for n in SIZES if n <= args.max_n)
    res = scaling_benchmark(sizes, args.direct_max_n, args.rebound_max_n, log=None if args.json else print)
    if args.json:
        print(json.dumps(res))
        return 0
    for line in table(res):
        print(line)
    cross = res["tree_crossover_n"]
    print(
        f"slopes (log t / log N): tree {_num(res['tree_slope'])} (N >= 10^4), direct "
        f"{_num(res['direct_slope'])}; crossover " + (f"N ~ {cross:.0f}" if cross else "none found")
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
