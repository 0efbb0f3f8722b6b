"""The report's charts (matplotlib, Agg backend): one function per chart.

Each function takes the report's results (JSON-ready dicts) and the output folder,
writes one PNG and returns ``{"file", "title", "reading"}``: the reading is one line
computed from the same numbers, saying what the chart shows.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import matplotlib.ticker  # noqa: E402
import numpy as np  # noqa: E402

DPI = 100
COLORS = {
    "phi=1/2": "C0",
    "phi=0 (euler)": "C3",
    "phi=1": "C1",
    "verlet": "C2",
    "boris": "C4",
    "verlet (B=0)": "C2",
}
#: marker, line style and marker size per method, so that curves lying on each other stay visible
STYLES = {
    "phi=1/2": ("o", "-", 9),
    "phi=0 (euler)": ("s", "-", 9),
    "phi=1": ("^", "--", 6),
    "verlet": ("D", "-", 6),
    "verlet (B=0)": ("D", "-", 6),
    "boris": ("x", "--", 7),
}


def _method_line(ax, x, y, label, text=None):
    marker, ls, ms = STYLES.get(label, ("o", "-", 6))
    ax.loglog(
        x,
        y,
        marker=marker,
        linestyle=ls,
        ms=ms,
        mfc="none" if marker not in ("x",) else None,
        color=COLORS.get(label),
        label=text or label,
    )


def _dt_axis(ax, dts):
    ax.set_xticks(dts)
    ax.set_xticklabels([f"{d:.3g}" for d in dts], fontsize=8)
    ax.minorticks_off()


def _save(fig, out: Path, name: str, layout: bool = True) -> str:
    if layout:
        fig.tight_layout()
    fig.savefig(out / name, dpi=DPI)
    plt.close(fig)
    return name


def _slope(ax, x, y0, order, label):
    x = np.asarray(x, float)
    ax.plot(x, y0 * (x / x[0]) ** order, "k:", lw=1)
    ax.text(x[-1], y0 * (x[-1] / x[0]) ** order, f" {label}", fontsize=8, va="center")


def _g(v):
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.3g}"


# ---------------------------------------------------------------- cases


def sliding(case: dict, out: Path) -> dict:
    data = case["data"]
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.2))
    tau = np.linspace(0, 1.25, 200)
    a.plot(tau, np.where(tau < 1, 2 * tau - tau**2, 1.0), "k-", lw=2, label="exact (docs/model.md §8.1)")
    labels, default_err, fine_err = [], [], []
    for k, (label, d) in enumerate(data.items()):
        tr = d["trace"]
        t = np.asarray(tr["t"]) / tr["stop_time"]
        s = np.asarray(tr["s"]) / tr["distance"]
        a.plot(t, s, "o", ms=3, color=f"C{k}", label=label, alpha=0.8)
        labels.append(label.replace(", ", "\n"))
        default_err.append(abs(d["errors"]["distance"]))
        fine_err.append(abs(d["fine_errors"]["distance"]) if "fine_errors" in d else np.nan)
    a.set_xlim(0, 1.25)
    a.set_xlabel("time / exact stop time T (1)")
    a.set_ylabel("distance slid / exact stop distance s (1)")
    a.set_title("s(t) at the default settings")
    a.legend(fontsize=7, loc="lower right")
    x = np.arange(len(labels))
    b.bar(x - 0.2, np.maximum(default_err, 1e-16), 0.4, label="default settings")
    b.bar(
        x + 0.2,
        np.nan_to_num(fine_err, nan=0.0) + 1e-16 * np.isfinite(fine_err),
        0.4,
        label="at the dt the warning recommends",
        hatch="//",
    )
    for k, (de, fe) in enumerate(zip(default_err, fine_err, strict=True)):
        if de > 5e-3 and not np.isfinite(fe):
            b.text(
                k, de * 1.6, "no coarse-step\nwarning fired", fontsize=7, ha="center", va="bottom", color="r"
            )
    b.axhline(5e-3, color="r", ls="--", lw=1, label="tolerance 0.5 %")
    b.set_yscale("log")
    b.set_ylim(1e-8, 1)
    b.set_xticks(x)
    b.set_xticklabels(labels, fontsize=8)
    b.set_ylabel("|stop distance error| (relative)")
    b.set_title("stop distance error")
    b.legend(fontsize=8)
    worst = max(data, key=lambda k: data[k]["errors"]["distance"])
    reading = (
        f"All six slides follow s(t) = v0 t - mu_d qE t^2/(2m); the largest default error is "
        f"{data[worst]['errors']['distance']:.2%} ({worst})"
        + (
            f", {data[worst]['fine_errors']['distance']:.3%} at the recommended dt"
            if "fine_errors" in data[worst]
            else ", with no coarse-step warning and no recommended dt"
        )
        + "."
    )
    return {
        "file": _save(fig, out, "sliding.png"),
        "title": "Sliding on the electrified wall (8.1)",
        "reading": reading,
    }


def spring_pair(case: dict, out: Path) -> dict:
    fig, ax = plt.subplots(figsize=(9, 5.2))
    from .common import MASS
    from .exact import spring_pair_u

    bits = []
    styles = ["-", "-", (0, (6, 3))]
    for k, (label, d) in enumerate(case["data"].items()):
        tr = d["trace"]
        t = np.asarray(tr["t"])
        ax.plot(
            t,
            np.asarray(tr["u"]) * 1e3,
            linestyle=styles[k % 3],
            lw=2.5 - 0.7 * k,
            color=f"C{k}",
            label=f"{label.replace('spring pair ', '')}: criterion {'back' if tr['comes_back'] else 'stays'}"
            f" ({d['spring_force']:.0f} N vs {d['static_limit']:.0f} N), solver "
            f"{'came back' if tr['came_back'] else 'stayed'}",
        )
        te = np.linspace(0, tr["stop_time"], 100)
        ax.plot(te, spring_pair_u(te, 5.0, MASS, 500.0, 1000.0, d["mu_d"]) * 1e3, "k--", lw=1)
        ax.axvline(tr["stop_time"], color=f"C{k}", ls=":", lw=1)
        bits.append(
            f"{label}: criterion says {'back' if tr['comes_back'] else 'stay'}, solver "
            f"{'came back' if tr['came_back'] else 'stayed'}"
        )
    ax.plot([], [], "k--", lw=1, label="exact u(t) up to the first stop (8.2)")
    ax.set_xlabel("time t (s)")
    ax.set_ylabel("excursion u = (d - L0)/2 (mm)")
    ax.set_title(
        "Two spring-bound particles sliding apart (k = 500 N/m, v0 = 5 m/s, E = 1000 N/C)", fontsize=10
    )
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=1)
    return {
        "file": _save(fig, out, "spring_pair.png"),
        "title": "Spring pair (8.2)",
        "reading": "; ".join(bits) + ".",
    }


def restitution(case: dict, out: Path) -> dict:
    pts = case["data"]["restitution_law"]
    fig, ax = plt.subplots(figsize=(7, 4))
    dv = np.linspace(0, 22, 300)
    ax.plot(dv, np.maximum(0.5 * (1 - dv / 10), 0.2), "k-", label="law e = max(e0 (1 - dv/v*), e_min)")
    ax.plot(
        [p["dv"] for p in pts], [p["e_solver"] for p in pts], "o", ms=8, mfc="none", label="solver head-on"
    )
    ax.plot([p["dv"] for p in pts], [p["e_rebound"] for p in pts], "x", ms=8, label="REBOUND hard spheres")
    ax.set_xlabel("closing speed dv_n (m/s)")
    ax.set_ylabel("restitution e = -(u_j' - u_i')/(u_j - u_i) (1)")
    ax.set_title("Velocity-dependent restitution (docs/model.md §3, 8.4)")
    ax.legend(fontsize=8)
    worst = max(abs(p["e_solver"] - p["e_law"]) for p in pts)
    return {
        "file": _save(fig, out, "restitution.png"),
        "title": "Restitution law (3, 8.4)",
        "reading": f"Solver and REBOUND follow the law at every closing speed (worst deviation {worst:.1e}).",
    }


def wall_impact(case: dict, out: Path) -> dict:
    split, paper = case["data"]["split"], case["data"]["paper"]
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.2))
    dts = [w["dt"] for w in split]
    tiny = 1e-16
    n_phases = 4

    def pen(w):
        return max(w["penetration"], tiny) if w["failed"] < n_phases else np.nan

    a.plot(dts, [pen(w) for w in split], "o-", label="default (split rule)")
    a.plot(dts, [pen(w) for w in paper], "s--", label="paper-literal rule (over the runs that completed)")
    failures = [f"{w['failed']}/{n_phases} at dt = {w['dt']:.3g} s" for w in paper if w["failed"]]
    if failures:
        fig.text(
            0.5,
            0.01,
            "paper-literal runs that failed (fixed point diverged): " + ", ".join(failures),
            ha="center",
            fontsize=8,
            color="C1",
        )
    a.axhline(0.05, color="r", ls="--", lw=1, label="5 % of a radius")
    a.set_xscale("log")
    a.set_yscale("log")
    a.set_xlabel("fixed step dt (s)")
    a.set_ylabel("largest penetration (radii)")
    a.set_title("penetration, worst of 4 arrival phases")
    a.legend(fontsize=8)

    def turn(w):
        g = w["turning_gap"]
        return max(abs(g), tiny) if g is not None and math.isfinite(g) else np.nan

    b.plot(dts, [turn(w) for w in split], "o-", label="default (split rule)")
    b.plot(dts, [turn(w) for w in paper], "s--", label="paper-literal rule")
    b.plot(dts, [w["bound"] for w in split], "r--", lw=1, label="bound c dt + skin")
    b.set_xscale("log")
    b.set_yscale("log")
    b.set_xlabel("fixed step dt (s)")
    b.set_ylabel("|gap| where it turns back (radii)")
    b.set_title("turning distance, worst of 4 arrival phases")
    b.legend(fontsize=8)
    for ax in (a, b):
        _dt_axis(ax, dts)
        ax.set_ylim(1e-16, 30)
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    turns = [turn(w) for w in split]
    reading = (
        f"The default rule turns the particle at the wall (|gap| <= {np.nanmax(turns):.1e} radii) and "
        f"penetrates at most {max(w['penetration'] for w in split):.1e} radii at every dt; the paper's "
        f"literal rule penetrates up to {max(w['penetration'] for w in paper):.2g} radii"
        + (
            f" and {sum(w['failed'] for w in paper)} of its runs failed"
            if any(w["failed"] for w in paper)
            else ""
        )
        + "."
    )
    return {
        "file": _save(fig, out, "wall_impact.png", layout=False),
        "title": "50 m/s wall impact: penetration and turning distance against dt (3, failure 2)",
        "reading": reading,
    }


def ledger(case: dict, out: Path) -> dict:
    fig, ax = plt.subplots(figsize=(7, 4.4))
    bits = []
    for label, d in case["data"].items():
        _method_line(ax, d["dts"], d["drift"], label, f"{label} (order {d['order']['fit']:.2f})")
        bits.append(f"{label} {d['order']['fit']:.2f}")
    d0 = next(iter(case["data"].values()))
    _dt_axis(ax, d0["dts"])
    _slope(ax, d0["dts"], d0["drift"][0] * 0.3, 2, "slope 2")
    ax.set_xlabel("fixed step dt (s)")
    ax.set_ylabel("largest energy drift max_t |H(t) - H(0)| (J)")
    ax.set_title("Energy ledger, 27-sphere contact-free cluster (docs/model.md §9)")
    ax.legend(fontsize=8)
    return {
        "file": _save(fig, out, "ledger.png"),
        "title": "Energy drift against dt (9)",
        "reading": "Observed drift orders: " + ", ".join(bits) + " (expected 2, 1, 1, 2).",
    }


def cluster_rebound(case: dict, out: Path) -> dict:
    fig, ax = plt.subplots(figsize=(7, 4.4))
    bits = []
    for label, d in case["data"]["methods"].items():
        _method_line(ax, d["dts"], d["error"], label, f"{label} (order {d['order']['fit']:.2f})")
        bits.append(f"{label} {d['order']['fit']:.2f}")
    _dt_axis(ax, d["dts"])
    ax.set_xlabel("fixed step dt (s)")
    ax.set_ylabel("end-time error max_i |r_i - r_i^REBOUND| / extent (1)")
    ax.set_title("N = 64 contact-free cluster (near field + Lorentz) vs REBOUND IAS15")
    ax.legend(fontsize=8)
    return {
        "file": _save(fig, out, "cluster_rebound.png"),
        "title": "Cluster against REBOUND",
        "reading": "Observed orders against REBOUND: " + ", ".join(bits) + ".",
    }


# ---------------------------------------------------------------- studies


def convergence(study: dict, out: Path) -> dict:
    fig, axes = plt.subplots(1, 2, figsize=(11, 5.2), layout="constrained")
    bits = []
    for ax, key, title in zip(
        axes,
        ("smooth", "collisions"),
        (
            "smooth: 27-sphere cluster (near field, E, B)",
            "with collisions: a sphere bouncing on the wall under E",
        ),
        strict=True,
    ):
        d = study[key]
        for label, m in d["methods"].items():
            _method_line(ax, d["dts"], m["error"], label, f"{label} ({m['order']['fit']:.2f})")
        _dt_axis(ax, d["dts"])
        ax.set_xlabel("fixed step dt (s)")
        ax.set_ylabel("end-time position error vs reference (m)")
        ax.set_title(title, fontsize=10)
        # below the axes: inside, it covered the lowest curve (Verlet on the smooth scene)
        ax.legend(
            fontsize=8,
            title="method (observed order)",
            title_fontsize=8,
            loc="upper center",
            bbox_to_anchor=(0.5, -0.11),
            ncol=3,
            frameon=False,
        )
        bits.append(key + ": " + ", ".join(f"{k} {m['order']['fit']:.2f}" for k, m in d["methods"].items()))
    return {
        "file": _save(fig, out, "convergence.png", layout=False),
        "title": "Observed order of accuracy",
        "reading": "; ".join(bits) + ".",
    }


def stability(study: dict, out: Path) -> dict:
    grid = np.asarray(study["grid"])
    fig, axes = plt.subplots(1, 3, figsize=(14, 5.0), sharey=True)
    titles = {
        "gyration": "gyration: x = |omega| dt",
        "spring": "spring pair: x = W dt, W = sqrt(2k/m)",
        "penalty": "linear wall penalty: x = W dt, W = sqrt(K/m)",
    }
    fail_y = {"phi=1/2": 0.16, "phi=1": 0.125}
    handles = {}
    for ax, (problem, prob) in zip(axes, study["problems"].items(), strict=True):
        for label, m in prob["methods"].items():
            if not m["applies"]:
                continue
            c = COLORS.get(label)
            rho = np.asarray([r if r is not None else np.nan for r in m["rho"]], float)
            marker, ls, ms = STYLES.get(label, ("o", "-", 6))
            (h,) = ax.loglog(
                grid,
                rho,
                marker=marker,
                linestyle=ls,
                ms=ms * 0.6,
                mfc="none" if marker != "x" else None,
                color=c,
                label=label,
            )
            handles[label] = h
            ax.loglog(grid, [t if t is not None else np.nan for t in m["theory"]], ":", lw=1.5, color=c)
            failed = np.asarray(m["failed"])
            if failed.any():
                ax.plot(grid[failed], np.full(failed.sum(), fail_y.get(label, 0.11)), "x", color=c, ms=6)
                ax.text(
                    grid[failed][0],
                    fail_y.get(label, 0.11) * 1.08,
                    f"{label}: no convergence",
                    fontsize=7,
                    color=c,
                    ha="right",
                )
        ax.axhline(1.0, color="k", lw=0.8)
        ax.set_xlabel(titles[problem] + " (1)")
        ax.set_title(problem, fontsize=10)
        ax.set_ylim(0.1, 30)
    axes[0].set_ylabel("amplification per step: spectral radius rho (1)")
    fig.legend(
        list(handles.values()),
        list(handles),
        loc="upper center",
        ncol=len(handles),
        fontsize=9,
        bbox_to_anchor=(0.5, 1.0),
    )
    fig.suptitle(
        "markers: measured (one-step map of the solver); dotted: theory; x: the fixed-point iteration "
        "did not converge",
        fontsize=9,
        y=0.91,
    )
    fig.tight_layout(rect=(0, 0, 1, 0.88))
    bits = []
    for problem, prob in study["problems"].items():
        for label in ("phi=1/2", "phi=1"):
            m = prob["methods"][label]
            bits.append(
                f"{problem} {label} largest converging x = {_g(m.get('largest_stable'))} "
                f"(theory {_g(m.get('iteration_limit_theory'))})"
            )
    fig.savefig(out / "stability.png", dpi=DPI)
    plt.close(fig)
    return {
        "file": "stability.png",
        "title": "Stability against stiffness",
        "reading": "Explicit Euler grows at every x; Verlet/Boris on oscillators blow up past x = 2; the "
        "implicit rules are stable wherever their iteration converges: " + "; ".join(bits) + ".",
    }


def _wp_axes(ax, curves: dict, title: str):
    styles = ["o-", "s-", "^-", "v-", "D-", "P-", "X-"]
    for k, (label, pts) in enumerate(curves.items()):
        t = [p["seconds"] for p in pts if p["status"] == "done"]
        e = [p["error"] for p in pts if p["status"] == "done"]
        ax.loglog(t, e, styles[k % len(styles)], ms=5, label=label, color=f"C{k}")
    ax.set_xlabel("wall-clock time of the run (s)")
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=7)


def wp_smooth(study: dict, key: str, out: Path) -> dict:
    fig, ax = plt.subplots(figsize=(7.5, 4.6))
    title = {"gyration": "gyration (3D preset)", "spring_pair": "spring pair on the wall (preset)"}[key]
    _wp_axes(ax, study[key]["curves"], "work-precision: " + title)
    ax.set_ylabel(
        {"gyration": "relative position error (1)", "spring_pair": "max(u_max, stop-time, u(t) errors) (1)"}[
            key
        ]
    )
    line = next((c for c in study["conclusions"] if c.startswith(key)), "")
    return {"file": _save(fig, out, f"wp_{key}.png"), "title": f"Work-precision: {title}", "reading": line}


def wp_cluster(study: dict, out: Path) -> dict:
    fields = study["cluster"]["fields"]
    fig, axes = plt.subplots(1, len(fields), figsize=(6.5 * len(fields), 6.0), sharey=True)
    axes = np.atleast_1d(axes)
    top = 1.0
    for ax, (E, entries) in zip(axes, fields.items(), strict=True):
        for k, (label, e) in enumerate(entries.items()):
            if "score" not in e:
                continue
            marker = "*" if label == "default" else ("s" if label.startswith("paper") else "o")
            sc = e["score"]["score"]
            top = max(top, sc if sc is not None and math.isfinite(sc) else 1.0)
            ax.loglog(
                [e["seconds_mean"]],
                [max(sc, 1e-2)],
                marker,
                ms=13 if marker == "*" else 8,
                color=f"C{k}",
                label=f"{label}: {sc:.2f} ({e['score']['worst']})",
            )
        ref = entries["reference (dt_max/16, tol 1e-10)"]
        ax.axvline(ref["seconds_mean"], color="k", ls=":", lw=1, label="time of a reference run")
        ax.axhline(1.0, color="r", ls="--", lw=1, label="accurate below this line")
        ax.set_xlabel("mean wall-clock time per run (s)")
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.set_title(
            f"cluster-impact E = {E} N/C, N = {study['cluster']['N']}, {study['cluster']['duration']:g} s,"
            f" {len(study['cluster']['seeds'])} seeds",
            fontsize=10,
        )
        ax.legend(
            fontsize=7,
            title="setting: score (worst figure)",
            title_fontsize=7,
            loc="upper center",
            bbox_to_anchor=(0.5, -0.13),
            ncol=2,
        )
    for ax in axes:
        ax.set_ylim(0.3, 2.0 * top)
    axes[0].set_ylabel("score: max |mean - mean_ref| / max(2 SE, floor) (1)")
    lines = [c for c in study["conclusions"] if c.startswith("cluster")]
    return {
        "file": _save(fig, out, "wp_cluster.png"),
        "title": "Work-precision: cluster-impact ensembles (accurate: score <= 1, red line)",
        "reading": " ".join(lines),
    }
