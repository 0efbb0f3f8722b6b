"""A contact-free cluster against REBOUND: trajectory error at the end time against dt.

N = 64 spheres on a jittered 4 x 4 x 4 lattice 0.6 m apart with small random velocities
(seeded), the near-field law of docs/model.md §2 (alpha1 = 0.5, beta1 = 1, alpha2 = 0.25, beta2
= 2, all pairs) and the Lorentz force q (E + v x B) with uniform E = (5, 2, 0) N/C and B =
(0, 0, 2) T, over 0.3 s. No pair comes near contact (checked: closest ~6 radii). REBOUND's IAS15 at its
default epsilon 1e-9 is the reference, confirmed by IAS15 at a fixed step of T/300 (a
different path: it must agree 1000x better than the best solver run).

For each integrator at fixed steps iterated to round-off (tol 1e-14): the relative
end-time error max_i |r_i(T) - r_i^ref(T)| / max_i |r_i^ref(T) - r_i(0)| and its observed
order, which must be within 0.15 of the method's order (2 for phi = 1/2 and Boris, 1 for
phi = 0 and phi = 1; Verlet, which needs B = 0, runs the same cluster without B against
its own REBOUND reference). 0.15 is the issue's bound on observed orders.
"""

from __future__ import annotations

import numpy as np

from solver.kernels import near_field as nf_kernels

from .. import rebound_check as rb
from ..common import MASS, CaseResult, observed_order, row, run_scene

LAW = {"alpha1": 0.5, "beta1": 1.0, "alpha2": 0.25, "beta2": 2.0}
E = [5.0, 2.0, 0.0]
B = [0.0, 0.0, 2.0]
DURATION = 0.3
METHODS = {
    "phi=1/2": ({"integrator.method": "fixed-phi", "integrator.phi": 0.5}, 2.0, True),
    "phi=1": ({"integrator.method": "fixed-phi", "integrator.phi": 1.0}, 1.0, True),
    "phi=0 (euler)": ({"integrator.method": "euler"}, 1.0, True),
    "boris": ({"integrator.method": "boris"}, 2.0, True),
    "verlet (B=0)": ({"integrator.method": "verlet"}, 2.0, False),
}
DTS_QUICK = (0.02, 0.01, 0.005)
DTS_FULL = (0.04, 0.02, 0.01, 0.005, 0.0025)


def initial(seed: int = 7, n: int = 4, spacing: float = 0.6) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    grid = np.array([[i, j, k] for i in range(n) for j in range(n) for k in range(n)], float) * spacing
    return grid + rng.uniform(-0.05, 0.05, grid.shape), rng.normal(scale=0.1, size=grid.shape)


def settings(P, V, dt, magnetic: bool, extra: dict) -> dict:
    return {
        "particles.positions": P.tolist(),
        "particles.velocities": V.tolist(),
        "particles.radii": [],
        "near_field.alpha1": LAW["alpha1"],
        "near_field.beta1": LAW["beta1"],
        "near_field.alpha2": LAW["alpha2"],
        "near_field.beta2": LAW["beta2"],
        "field.E": E,
        "field.B": B if magnetic else [0.0, 0.0, 0.0],
        "integrator.dt0": dt,
        "integrator.dt_max": dt,
        "integrator.tol": 1e-14,
        "integrator.max_iterations": 200,
        "duration": DURATION,
        "analysis": "none",
        "output.trace": [],
        "contact": None,
        **extra,
    }


def reference(P, V, magnetic: bool) -> dict:
    n = len(P)
    args = (P, V, np.full(n, MASS), np.ones(n), LAW, E, B if magnetic else [0.0, 0.0, 0.0], DURATION)
    ref = rb.cluster(*args)
    check = rb.cluster(*args, samples=1, fixed_dt=DURATION / 300)
    ref["confirm"] = float(np.max(np.linalg.norm(check["positions"] - ref["positions"], axis=1)))
    ref["extent"] = float(np.max(np.linalg.norm(ref["positions"] - P, axis=1)))
    return ref


def run(quick: bool = True, overrides: dict | None = None) -> CaseResult:
    cr = CaseResult("cluster_rebound", "Contact-free cluster (N = 64) against REBOUND", "2, 4, 5")
    P, V = initial()
    refs = {True: reference(P, V, True), False: reference(P, V, False)}
    dts = DTS_QUICK if quick else DTS_FULL
    study = {}
    finest = np.inf
    for label, (extra, order_expected, magnetic) in METHODS.items():
        ref = refs[magnetic]
        errs, times = [], []
        for dt in dts:
            res = run_scene("head-on", settings(P, V, dt, magnetic, extra), overrides)
            if res.status != "done":
                errs.append(np.inf)
                times.append(res.wall_time_s)
                continue
            err = float(np.max(np.linalg.norm(res.positions - ref["positions"], axis=1))) / ref["extent"]
            errs.append(err)
            times.append(res.wall_time_s)
        finest = min(finest, errs[-1])
        order = observed_order(dts, errs)
        study[label] = {
            "dts": list(dts),
            "error": errs,
            "wall_time_s": times,
            "order": order,
            "expected": order_expected,
        }
        cr.rows.append(
            row(
                f"cluster vs REBOUND, {label}: observed order",
                order_expected,
                order["fit"],
                0.15,
                kind="absolute",
                section="4, 5",
                justification="the method's order; 0.15 is the issue's bound on observed orders",
                extra={"pairwise": order["pairwise"], "errors": errs},
            )
        )
    for magnetic, ref in refs.items():
        tag = "with B" if magnetic else "B = 0"
        cr.rows.append(
            row(
                f"REBOUND reference ({tag}) confirmed: |adaptive - fixed-step IAS15| / extent",
                0.0,
                ref["confirm"] / ref["extent"],
                1e-3 * finest,
                kind="bound",
                section="-",
                justification="the reference must be 1000x closer than the best solver run",
            )
        )
        cr.rows.append(
            row(
                f"cluster ({tag}) stays contact-free: 2a / closest distance",
                0.0,
                0.1 / ref["min_distance"],
                1.0,
                kind="bound",
                section="2",
                justification="below 1 no pair touches (2a = 0.1 m)",
            )
        )
    # the same cluster with the near field by the tree (docs/model.md §2.6): its end-time error
    # stays within the direct run's plus the tree's own bound, (1/2) T^2 * 2 max|dF| / m from
    # the measured largest relative force error (2: the error varies along the path)
    dt = dts[-1]
    extra = {"integrator.method": "fixed-phi", "integrator.phi": 0.5}
    tree_keys = {"near_field.method": "tree", "near_field.theta": 0.6, "near_field.leaf_size": 4}
    direct_run = run_scene("head-on", settings(P, V, dt, True, extra), overrides)
    tree_run = run_scene("head-on", settings(P, V, dt, True, {**extra, **tree_keys}), overrides)
    if direct_run.status == tree_run.status == "done" and tree_run.near_field.get("method") == "tree":
        ref = refs[True]
        R0 = np.ascontiguousarray(P.T)
        F0 = np.zeros_like(R0)
        nf_kernels.near_field_b12(R0[0], R0[1], R0[2], LAW["alpha1"], LAW["alpha2"], *F0)
        info = tree_run.near_field
        bound = DURATION**2 * info["error_max"] * float(np.linalg.norm(F0, axis=0).max()) / MASS
        err_direct = float(np.max(np.linalg.norm(direct_run.positions - ref["positions"], axis=1)))
        err_tree = float(np.max(np.linalg.norm(tree_run.positions - ref["positions"], axis=1)))
        cr.rows.append(
            row(
                f"cluster vs REBOUND with the tree (theta 0.6), phi=1/2 at dt {dt:g}: end error / "
                "(direct run's error + the tree's bound)",
                0.0,
                err_tree / (err_direct + bound),
                1.0,
                kind="bound",
                section="2.6",
                justification="tree force error (measured, largest of 256 sampled) integrated over T: "
                "(1/2) T^2 * 2 max|dF| / m, added to the integrator's error",
                notes=f"tree force error median {info['error_median']:.2g}, largest {info['error_max']:.2g}; "
                f"direct run's error {err_direct:.3g} m, bound {bound:.3g} m",
            )
        )
    cr.data = {
        "methods": study,
        "reference": {
            ("with_B" if k else "B0"): {
                "seconds": v["seconds"],
                "steps": v["steps"],
                "confirm": v["confirm"],
                "extent": v["extent"],
                "min_distance": v["min_distance"],
            }
            for k, v in refs.items()
        },
    }
    cr.charts.append(
        {
            "file": "cluster_rebound.png",
            "kind": "cluster_rebound",
            "title": "Contact-free cluster: end-time error against REBOUND",
            "reading": "",
        }
    )
    return cr
