"""Speed against accuracy: work-precision diagrams [docs/model.md §4, 5, 7].

Error against wall-clock time (the solver's own step-loop time, ``RunResult.wall_time_s``,
the best of ``repeats`` runs), one curve per integrator/setting:

(a) gyration (the 3D ``gyration`` preset; one turn in --quick, 0.2 s = 3 turns in full):
    relative position error against the closed form of docs/model.md §8.3;
(b) the spring pair (the ``spring-pair`` preset, docs/model.md §8.2): the largest of the
    relative u_max error, the relative stop-time error and max |u - u_exact|/u_max;
(c) cluster-impact (docs/model.md §7; N = 100, 0.2 s in --quick, the full scene in full) at
    E = 1000 and 10^4 N/C: chaotic, so ensembles of seeds (8 in --quick, 8 in full)
    are compared with a reference ensemble (adaptive phi, dt_max/16, tol 1e-10, the same
    seeds) on the figures of merit of docs/model.md §6. A setting is accurate when every mean
    figure lies within two combined standard errors (sqrt(se_a^2 + se_ref^2)) of the
    reference's, or within an absolute floor for figures near zero (deposition fraction:
    one particle, 1/N; lengths: 0.02 a = 1 mm; var_x: (0.1 a)^2). Its score is
    max over figures |mean - mean_ref| / max(2 se, floor): accurate iff score <= 1.
    The reference is confirmed by one more halving (dt_max/32, scored the same way).

Settings: the default (adaptive phi, dt_max = 2.5e-3, TOL = 1e-3), the same with a tight
TOL, the paper's scheme taken literally (the named setting ``paper-literal``), fixed-step phi
= 1/2, forward Euler, Verlet (no B), Boris; each over a few step sizes.
"""

from __future__ import annotations

import math
import time

import numpy as np

from solver.scene import load_setting

from .. import exact
from ..cases import gyration as gy
from ..cases import spring_pair as sp
from ..common import MASS, RADIUS, plain, run_scene

PAPER_LITERAL = load_setting("paper-literal")

D = 2.5e-3
#: The printed step law can return a factor of exactly 1 after a rejection (err stalls at
#: TOL), and the retry is then the identical attempt: it can never succeed. PAPER_LITERAL
#: allows 100000 such rejections in a row (16 s per run); here a run stops after 200 of
#: them. It fails either way; failed runs are left out of the ensemble means (and counted).
PAPER_REJECTIONS = 200


def _best(base, settings, repeats):
    best = None
    for _ in range(repeats):
        res = run_scene(base, settings)
        if best is None or res.wall_time_s < best.wall_time_s:
            best = res
        if res.status != "done" or res.wall_time_s > 0.5:
            break
    return best


def _curves_smooth():
    """(label, list of overrides per point) for (a) and (b)."""
    adaptive = [{"integrator.dt_max": d, "integrator.dt0": d} for d in (D, D / 2.5, D / 6.25, D / 15.625)]
    fixed = [
        {"integrator.dt0": d, "integrator.dt_max": d} for d in (D, D / 2.5, D / 6.25, D / 15.625, D / 39.0625)
    ]
    fine = [{"integrator.dt0": d, "integrator.dt_max": d} for d in (D / 25, D / 62.5, D / 156.25)]
    return {
        "adaptive-phi (default, TOL 1e-3)": [dict(p) for p in adaptive],
        "adaptive-phi TOL 1e-8": [{**p, "integrator.tol": 1e-8} for p in adaptive],
        "paper-literal": [{**p, **PAPER_LITERAL} for p in adaptive],
        "fixed-phi 1/2 (tol 1e-10)": [
            {**p, "integrator.method": "fixed-phi", "integrator.tol": 1e-10} for p in fixed
        ],
        "boris": [{**p, "integrator.method": "boris"} for p in fixed],
        "verlet": [{**p, "integrator.method": "verlet"} for p in fixed],
        "euler": [{**p, "integrator.method": "euler"} for p in fine],
    }


def gyration_curves(quick: bool, repeats: int) -> dict:
    sc = gy.SCENES["preset (q=1, E=(100,0,30), B=(0,0,100))"]
    duration = 2 * math.pi / gy.omega_of(sc) if quick else 0.2
    out = {}
    for label, points in _curves_smooth().items():
        if label == "verlet":
            continue  # needs B = 0
        curve = []
        for over in points:
            s = {**gy.settings(sc, "adaptive-phi", over.get("integrator.dt0", D), duration, 1e-3), **over}
            res = _best("gyration", s, repeats)
            err = gy.errors(res.traces[0], sc)["relative"] if res.status == "done" else math.nan
            curve.append(
                {
                    "settings": over,
                    "error": err,
                    "seconds": res.wall_time_s,
                    "status": res.status,
                    "steps": res.steps["accepted"],
                    "rejected": res.steps["rejected"],
                }
            )
        out[label] = curve
    return {"curves": out, "error": "max_t |r - r_exact| / max_t |r_exact - r0|", "duration": duration}


def spring_curves(quick: bool, repeats: int) -> dict:
    mu_d, mu_s = sp.SETTINGS[0]
    ref = exact.spring_pair(sp.V0, MASS, sp.K, sp.E, mu_d, mu_s)
    out = {}
    for label, points in _curves_smooth().items():
        curve = []
        for over in points:
            s = {"duration": 0.06, **over}
            res = _best("spring-pair", s, repeats)
            if res.status == "done":
                m = sp.measure(res)
                before = m["t"] <= ref["stop_time"]
                u_ex = exact.spring_pair_u(m["t"][before], sp.V0, MASS, sp.K, sp.E, mu_d)
                err = max(
                    abs(m["u_max"] / ref["u_max"] - 1.0),
                    abs(m["stop"] / ref["stop_time"] - 1.0) if m["stop"] else math.inf,
                    float(np.max(np.abs(m["u"][before] - u_ex)) / ref["u_max"]),
                )
            else:
                err = math.nan
            curve.append(
                {
                    "settings": over,
                    "error": err,
                    "seconds": res.wall_time_s,
                    "status": res.status,
                    "steps": res.steps["accepted"],
                    "rejected": res.steps["rejected"],
                }
            )
        out[label] = curve
    return {"curves": out, "error": "max(|u_max err|, |stop time err|, max|u - u_exact|/u_max)"}


# ---------------------------------------------------------------- (c) cluster ensembles

FOMS = ("deposition_fraction", "mean_x", "var_x", "mean_d", "std_d")


def floors(n: int) -> dict:
    """Absolute floors of the accuracy test, per figure (see the module docstring)."""
    return {
        "deposition_fraction": 1.0 / n,
        "mean_x": 0.02 * RADIUS,
        "var_x": (0.1 * RADIUS) ** 2,
        "mean_d": 0.02 * RADIUS,
        "std_d": 0.02 * RADIUS,
    }


def cluster_settings(quick: bool) -> dict:
    """label -> overrides of the cluster-impact settings charted in (c)."""
    out = {
        "reference (dt_max/16, tol 1e-10)": {
            "integrator.dt_max": D / 16,
            "integrator.dt0": D / 16,
            "integrator.tol": 1e-10,
        },
        "confirmation (dt_max/32, tol 1e-10)": {
            "integrator.dt_max": D / 32,
            "integrator.dt0": D / 32,
            "integrator.tol": 1e-10,
        },
        "default": {},
        "paper-literal": {**PAPER_LITERAL, "integrator.max_rejections": PAPER_REJECTIONS},
        "adaptive-phi dt_max/4": {"integrator.dt_max": D / 4, "integrator.dt0": D / 4},
        "fixed-phi dt_max": {"integrator.method": "fixed-phi", "integrator.dt0": D},
        "verlet dt_max": {"integrator.method": "verlet", "integrator.dt0": D},
        "verlet dt_max/4": {"integrator.method": "verlet", "integrator.dt0": D / 4},
        "boris dt_max": {"integrator.method": "boris", "integrator.dt0": D},
        "euler dt_max/4": {"integrator.method": "euler", "integrator.dt0": D / 4},
    }
    return out


_ENSEMBLES: dict = {}


def ensemble(E: float, label: str, over: dict, quick: bool, seeds) -> dict:
    key = (E, label, quick, tuple(seeds))
    if key in _ENSEMBLES:
        return _ENSEMBLES[key]
    base = {"field.E": [E, 0.0, 0.0]}
    if quick:
        base.update({"particles.count": 100, "duration": 0.2})
    values, seconds, statuses = [], [], []
    for seed in seeds:
        res = run_scene("cluster-impact", {**base, "seed": int(seed), **over})
        values.append([res.fom.get(k, math.nan) if res.status == "done" else math.nan for k in FOMS])
        seconds.append(res.wall_time_s)
        statuses.append(res.status)
    v = np.asarray(values, float)
    out = {
        "E": E,
        "label": label,
        "settings": over,
        "seeds": list(seeds),
        "values": v.tolist(),
        "mean": np.nanmean(v, axis=0).tolist(),
        "se": (
            np.nanstd(v, axis=0, ddof=1) / np.sqrt(np.maximum(np.sum(np.isfinite(v), axis=0), 1))
        ).tolist(),
        "seconds_mean": float(np.mean(seconds)),
        "statuses": statuses,
        "completed": sum(st == "done" for st in statuses),
    }
    _ENSEMBLES[key] = out
    return out


def score(a: dict, ref: dict, n: int) -> dict:
    fl = floors(n)
    per = {}
    for k, name in enumerate(FOMS):
        diff = a["mean"][k] - ref["mean"][k]
        se = math.sqrt(a["se"][k] ** 2 + ref["se"][k] ** 2)
        allowed = max(2.0 * se, fl[name])
        per[name] = {
            "difference": diff,
            "combined_se": se,
            "allowed": allowed,
            "score": abs(diff) / allowed if allowed > 0 else math.inf,
            "relative": diff / ref["mean"][k] if ref["mean"][k] else math.nan,
        }
    worst = max(per.values(), key=lambda p: p["score"] if math.isfinite(p["score"]) else math.inf)
    return {
        "per_fom": per,
        "score": worst["score"],
        "worst": max(per, key=lambda k: per[k]["score"]),
        "accurate": bool(all(p["score"] <= 1.0 for p in per.values())),
    }


def cluster_study(quick: bool, fields=(1000.0, 1.0e4)) -> dict:
    seeds = range(1, 9)
    n = 100 if quick else 1000
    out = {
        "fields": {},
        "foms": list(FOMS),
        "floors": floors(n),
        "N": n,
        "duration": 0.2 if quick else 1.0,
        "seeds": list(seeds),
    }
    for E in fields:
        settings = cluster_settings(quick)
        ref = ensemble(
            E, "reference (dt_max/16, tol 1e-10)", settings["reference (dt_max/16, tol 1e-10)"], quick, seeds
        )
        entries = {}
        for label, over in settings.items():
            if (
                quick
                and E != fields[0]
                and label
                not in (
                    "reference (dt_max/16, tol 1e-10)",
                    "confirmation (dt_max/32, tol 1e-10)",
                    "default",
                    "paper-literal",
                )
            ):
                continue
            ens = ref if label.startswith("reference") else ensemble(E, label, over, quick, seeds)
            entries[label] = {
                **ens,
                **({"score": score(ens, ref, n)} if not label.startswith("reference") else {}),
            }
        out["fields"][f"{E:g}"] = entries
    return out


def compare_with_default(cluster: dict) -> dict:
    """Score every ensemble against the default one too: which differences come from the
    step size and which from the integrator (same test, same floors)."""
    for entries in cluster["fields"].values():
        default = entries.get("default")
        if default is None:
            continue
        for label, e in entries.items():
            if label != "default":
                e["score_vs_default"] = score(e, default, cluster["N"])
    return cluster


def chain_demo() -> dict:
    """Why the cluster has no step-converged reference: an inelastic cascade.

    Three spheres 0.025 m apart hit the wall at 50 m/s (no field). The event-driven
    solution has 36 binary collisions, the last ones about 1e-12 s apart; the solver's
    final velocities are compared at shrinking fixed steps.
    """
    law = lambda dv: exact.restitution(dv, 0.5, 0.2, 10.0)  # noqa: E731
    ev = exact.chain_impact(3, 0.025, 50.0, RADIUS, law)
    pos = [[5.95 - 0.025 - k * (2 * RADIUS + 0.025), 0, 0] for k in range(3)]
    runs = []
    for dt in (2.5e-3, 6.25e-4, 1.5625e-4, 3.90625e-5, 9.765625e-6):
        res = run_scene(
            "wall-impact",
            {
                "particles.positions": pos,
                "particles.velocities": [[50, 0, 0]] * 3,
                "integrator.method": "fixed-phi",
                "integrator.dt0": dt,
                "duration": 0.02,
                "analysis": "none",
                "output.trace": [],
            },
        )
        v = sorted(res.velocities[:, 0].tolist(), reverse=True)
        runs.append({"dt": dt, "velocities": v})
    return {"event_driven": ev, "solver": runs}


def run(quick: bool = True) -> dict:
    t0 = time.perf_counter()
    repeats = 2 if quick else 3
    out = {"gyration": gyration_curves(quick, repeats), "spring_pair": spring_curves(quick, repeats)}
    # the cluster-impact settings are judged against the soft reference by the
    # cluster_ensemble case (verify.studies.reference), not against a dt_max/16 run
    out["chain"] = chain_demo()
    out["conclusions"] = conclusions(out)
    out["seconds"] = time.perf_counter() - t0
    return plain(out)


def cheapest(curves: dict, target: float) -> tuple[str | None, float]:
    """The setting that reaches error <= target in the least time (its first such point)."""
    best, best_t = None, math.inf
    for label, pts in curves.items():
        for p in pts:
            if (
                p["status"] == "done"
                and p["error"] is not None
                and np.isfinite(p["error"])
                and p["error"] <= target
            ):
                if p["seconds"] < best_t:
                    best, best_t = label, p["seconds"]
    return best, best_t


def conclusions(out: dict) -> list[str]:
    lines = []
    for scene_name in ("gyration", "spring_pair"):
        curves = out[scene_name]["curves"]
        bits = []
        for target in (1e-2, 1e-4, 1e-6):
            who, t = cheapest(curves, target)
            bits.append(
                f"error <= {target:g}: {who} ({t * 1e3:.3g} ms)" if who else f"error <= {target:g}: none"
            )
        lines.append(f"{scene_name}: cheapest setting to reach " + "; ".join(bits))
    for E, entries in out.get("cluster", {"fields": {}})["fields"].items():
        acc = [
            lab
            for lab, e in entries.items()
            if "score" in e and e["score"]["accurate"] and not lab.startswith("confirmation")
        ]
        conf = entries.get("confirmation (dt_max/32, tol 1e-10)", {}).get("score", {})
        same = [lab for lab, e in entries.items() if e.get("score_vs_default", {}).get("accurate")]
        differ = [
            lab
            for lab, e in entries.items()
            if "score_vs_default" in e and not e["score_vs_default"]["accurate"]
        ]
        lines.append(
            f"cluster-impact E={E}: indistinguishable from the default (score <= 1 against it): "
            f"{', '.join(same) if same else 'none'}; "
            f"distinguishable: {', '.join(differ) if differ else 'none'}"
        )
        lines.append(
            f"cluster-impact E={E}: accurate settings: {', '.join(acc) if acc else 'none'}; "
            f"reference confirmed by halving: {'yes' if conf.get('accurate') else 'no'} "
            f"(score {conf.get('score', math.nan):.3g}, worst figure {conf.get('worst', '-')})"
        )
    return lines
