"""Charts of a sweep (PNG): figures of merit against |E|, and deposits seen from the wall.

``figures_of_merit.png``: six panels against the field strength |E| (symmetric log axis,
markers at the measured fields; lines join only neighbouring decades), mean +- standard
error over the replicas, one colour per grid group (B, restitution law, other axes), solid
for all remaining particles and dashed for the deposited ones (docs/model.md section 6):
the deposition fraction within d_tar, the fraction on the wall, the layer thickness as the
distance of the mean x from the wall, the standard deviations of x and d, and the mean d.

``deposits.png``: the final positions of a few points in the y-z plane, as seen from the
wall, all panels with the same axes and the same colour scale: deposited particles
(touching the wall) as dark discs of their true size, free ones as triangles coloured by
their distance from the wall.
"""

from __future__ import annotations

import math
from pathlib import Path

import h5py
import numpy as np

from .frame import load, wall_geometry
from .table import number, with_derived

#: (column of the remaining particles, column of the deposited ones or None, label, unit)
FIGURES = (
    (
        "fom_deposition_fraction",
        "dep_deposition_fraction",
        "deposition fraction: within d_tar",
        "fraction of N",
    ),
    ("dep_fraction", None, "on the wall at the end", "fraction of N"),
    ("thickness", "dep_thickness", "layer thickness: mean x from the wall", "m"),
    ("fom_std_x", "dep_std_x", "spread of the layer: std of x", "m"),
    ("fom_mean_d", "dep_mean_d", "mean radial distance d", "m"),
    ("fom_std_d", "dep_std_d", "spread of d: std of d", "m"),
)
DEPOSITED_COLOUR = "0.15"


def _group_label(row, columns) -> str:
    parts = []
    if "B_x" in columns:
        b = np.array([row["B_x"], row["B_y"], row["B_z"]], float)
        parts.append(f"|B| = {number(float(np.linalg.norm(b)))} T" if np.all(np.isfinite(b)) else "B = 0 T")
    if "restitution_law" in columns:
        if row["restitution_law"] == "constant":
            parts.append(f"e = {number(row['restitution_e0'])}")
        elif row["restitution_law"]:
            parts.append(
                f"e0 = {number(row['restitution_e0'])}, e_min = {number(row['restitution_e_min'])}, "
                f"v* = {number(row['restitution_v_star'])} m/s"
            )
    others = [c for c in columns if "." in c]
    parts += [
        f"{c.rsplit('.', 1)[-1]} = {number(row[c]) if not isinstance(row[c], str) else row[c]}"
        for c in others
    ]
    return ", ".join(parts) or "all points"


def _scene_line(done) -> str:
    """'N = 300 particles, 0.25 s, d_tar = 2 m' from the done points (ranges where they vary)."""

    def span(values, unit):
        values = np.unique(np.asarray(values, float))
        text = number(values[0]) if values.size == 1 else f"{number(values.min())}-{number(values.max())}"
        return text + unit

    n = done["fom_count"] + done["fom_removed"]
    return (
        f"N = {span(n, '')} particles, {span(done['t_end'], ' s')}, d_tar = {span(done['fom_d_tar'], ' m')}"
    )


def _segments(x: np.ndarray) -> list[slice]:
    """Runs of sorted field strengths in which neighbours are at most a decade apart (0
    joins 1 at most): lines are drawn within a run, never across an empty decade."""
    runs, start = [], 0
    for k in range(1, len(x)):
        a, b = x[k - 1], x[k]
        near = (b <= 1.0 + 1e-9) if a <= 0.0 else (b <= 10.0 * a * (1 + 1e-9))
        if not near:
            runs.append(slice(start, k))
            start = k
    runs.append(slice(start, len(x)))
    return runs


def _plot_series(ax, stats, colour, dashed: bool):
    x = stats["E_mag"].to_numpy(float)
    y = stats["mean"].to_numpy(float)
    err = stats["se"].to_numpy(float)
    ok = np.isfinite(y)
    x, y, err = x[ok], y[ok], np.nan_to_num(err[ok])
    if x.size == 0:
        return
    ax.errorbar(
        x,
        y,
        yerr=err,
        fmt="s" if dashed else "o",
        ms=5 if dashed else 6,
        capsize=3,
        color=colour,
        mfc="white" if dashed else colour,
        mew=1.3,
        ls="none",
        zorder=3,
    )
    for run in _segments(x):
        if run.stop - run.start > 1:
            ax.plot(x[run], y[run], ls="--" if dashed else "-", color=colour, lw=1.2, zorder=2)


def _field_axis(ax, fields: np.ndarray):
    ax.set_xscale("symlog", linthresh=1.0, linscale=0.5)
    top = max(float(fields.max()), 1.0)
    ax.set_xlim(-0.3, top * 2.0)
    decades = [0.0] + [10.0**k for k in range(0, int(math.floor(math.log10(top))) + 1)]
    ax.set_xticks(decades)
    ax.set_xticklabels(
        ["0"]
        + [("1" if d == 1 else "10" if d == 10 else f"$10^{{{int(math.log10(d))}}}$") for d in decades[1:]]
    )
    ax.minorticks_off()
    ax.set_xlabel("|E| (N/C)")


def plot_results(path: str | Path, out: str | Path, points: list[str] | None = None) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    frame = load(path)
    written: list[Path] = []
    if frame.empty:
        return written
    frame = with_derived(frame, path)
    geo = wall_geometry(path, frame)
    frame = frame.join(geo)
    done = frame[frame["status"] == "done"].copy()
    if done.empty:
        return written
    columns = list(done.columns)
    if "E_x" in columns:
        done["E_mag"] = np.linalg.norm(done[["E_x", "E_y", "E_z"]].to_numpy(float), axis=1)
    else:
        done["E_mag"] = 0.0
    done["group"] = [_group_label(r, columns) for _, r in done.iterrows()]
    replicas = done.groupby(["group", "E_mag"]).size()
    reps = (
        number(int(replicas.max()))
        if replicas.min() == replicas.max()
        else f"{number(int(replicas.min()))}-{number(int(replicas.max()))}"
    )
    groups = list(dict.fromkeys(done.sort_values("index")["group"]))
    colours = {g: f"C{k % 10}" for k, g in enumerate(groups)}

    fig, axes = plt.subplots(2, 3, figsize=(15, 8.6), layout="constrained")
    fields = done["E_mag"].to_numpy(float)
    for ax, (key, dep_key, label, unit) in zip(axes.flat, FIGURES, strict=True):
        for group in groups:
            rows = done[done["group"] == group]
            for col, dashed in ((key, False), (dep_key, True)):
                if col is None or col not in rows or not np.isfinite(rows[col].to_numpy(float)).any():
                    continue
                stats = rows.groupby("E_mag")[col].agg(["mean", "std", "count"]).reset_index()
                stats["se"] = stats["std"] / np.sqrt(stats["count"])
                _plot_series(ax, stats, colours[group], dashed)
        _field_axis(ax, fields)
        ax.set_title(label, fontsize=10)
        ax.set_ylabel(f"{label.split(':')[0]} ({unit})")
        if unit == "fraction of N":
            ax.set_ylim(-0.03, 1.03)
        ax.grid(True, alpha=0.3)
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color=colours[g], marker="o", ls="-", label=g) for g in groups]
    handles += [
        Line2D([], [], color="0.3", marker="o", ls="-", label="all remaining particles"),
        Line2D([], [], color="0.3", marker="s", mfc="white", ls="--", label="deposited particles"),
    ]
    fig.legend(
        handles=handles, loc="outside lower center", ncol=min(len(handles), 4), fontsize=9, frameon=False
    )
    fig.suptitle(
        f"{Path(path).name}: figures of merit against the field; {_scene_line(done)}; "
        f"mean ± standard error over {reps} replicas",
        fontsize=11,
    )
    target = out / "figures_of_merit.png"
    fig.savefig(target, dpi=110)
    plt.close(fig)
    written.append(target)
    written.append(_deposits(path, out, done, _choose(done, points), plt))
    return written


def _deposits(path, out: Path, done, chosen, plt) -> Path:
    from matplotlib.colors import Normalize
    from matplotlib.lines import Line2D

    d_tar = float(done["fom_d_tar"].iloc[0])
    shown = []
    with h5py.File(path, "r", locking=False) as f:
        for _, row in chosen.iterrows():
            start, count = int(row["positions_offset"]), int(row["positions_count"])
            pos = f["positions"][start : start + count]
            if math.isfinite(row["wall_x"]):
                distance = row["wall_facing"] * (pos[:, 0] - row["wall_x"])  # centre to the wall (m)
                on_wall = distance - row["radius"] <= max(1e-3, 1e-3) * row["radius"] + 1e-12
            else:  # the definition could not be resolved: no wall, no deposit flag
                distance = pos[:, 0] - pos[:, 0].min()
                on_wall = np.zeros(len(pos), bool)
            shown.append((row, pos, distance, on_wall))
    lim = max([d_tar * 1.1] + [float(np.abs(p[:, 1:]).max()) * 1.05 for _, p, _, _ in shown if len(p)])
    free = [d[~w] for _, _, d, w in shown]
    # one colour scale for every panel; its top at the 98th percentile of the free particles'
    # distances, so that a few stragglers far out do not flatten the rest
    every_free = np.concatenate([x for x in free if x.size] or [np.zeros(1)])
    top = max(float(np.percentile(every_free, 98)), 0.1)
    norm = Normalize(vmin=0.0, vmax=top)
    cmap = plt.get_cmap("viridis")
    n = len(shown)
    ncols = min(n, 3)
    nrows = (n + ncols - 1) // ncols
    fig, axes = plt.subplots(
        nrows, ncols, figsize=(4.7 * ncols + 1.2, 4.9 * nrows + 0.9), squeeze=False, layout="constrained"
    )
    for ax, (row, pos, distance, on_wall) in zip(axes.flat, shown, strict=False):
        ax.set_xlim(-lim, lim)
        ax.set_ylim(-lim, lim)
        ax.set_aspect("equal")
        # true-size discs for the deposit: the marker's diameter in points from the axes' scale
        fig.canvas.draw_idle()
        width_pt = ax.get_window_extent().width * 72.0 / fig.dpi
        radius = float(row["radius"]) if math.isfinite(row["radius"]) else 0.01 * lim
        diameter = 2.0 * radius * width_pt / (2.0 * lim)
        far = ~on_wall
        order = np.argsort(-distance[far])  # the nearest to the wall on top
        ax.scatter(
            pos[far, 1][order],
            pos[far, 2][order],
            c=distance[far][order],
            cmap=cmap,
            norm=norm,
            marker="^",
            s=max(diameter * 1.3, 4.0) ** 2,
            linewidths=0,
            zorder=2,
        )
        ax.scatter(
            pos[on_wall, 1],
            pos[on_wall, 2],
            color=DEPOSITED_COLOUR,
            marker="o",
            s=max(diameter, 2.0) ** 2,
            linewidths=0,
            zorder=3,
        )
        ax.add_patch(plt.Circle((0, 0), d_tar, fill=False, ls="--", color="C3", lw=1.0, zorder=4))
        ax.set_xlabel("y (m)")
        ax.set_ylabel("z (m)")
        ax.grid(True, alpha=0.25)
        ax.set_title(
            f"|E| = {number(row['E_mag'])} N/C, {row['group']}\nseed {row['seed']}: "
            f"on the wall {row['dep_fraction']:.2f}, "
            f"within d_tar {row['fom_deposition_fraction']:.2f}",
            fontsize=9,
        )
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    sm = plt.cm.ScalarMappable(norm=norm, cmap=cmap)
    fig.colorbar(
        sm,
        ax=axes,
        label="distance from the wall (m)",
        shrink=0.85,
        extend="max" if every_free.max() > top else "neither",
    )
    handles = [
        Line2D(
            [], [], color=DEPOSITED_COLOUR, marker="o", ls="none", ms=7, label="deposited (touching the wall)"
        ),
        Line2D(
            [],
            [],
            color=cmap(0.6),
            marker="^",
            ls="none",
            ms=7,
            label="free (colour: distance from the wall)",
        ),
        Line2D([], [], color="C3", ls="--", label=f"d_tar = {number(d_tar)} m"),
    ]
    fig.legend(handles=handles, loc="outside lower center", ncol=3, fontsize=9, frameon=False)
    fig.suptitle(
        f"{Path(path).name}: final positions seen from the wall (y-z plane); {_scene_line(done)}", fontsize=11
    )
    target = out / "deposits.png"
    fig.savefig(target, dpi=110)
    plt.close(fig)
    return target


def _choose(done, points):
    if points:
        keys = set(points)
        pick = done[done["point_id"].isin(keys) | done["index"].astype(str).isin(keys)]
        if pick.empty:
            from .grid import SweepError

            raise SweepError(f"--points {' '.join(points)}: none of them is a done point of this sweep")
        return pick
    first = done[done["replica"] == done["replica"].min()]
    order = first.sort_values(["E_mag", "index"])
    # up to six, spread over the range, the first and the last included
    picks = np.unique(np.linspace(0, len(order) - 1, min(6, len(order))).round().astype(int))
    return order.iloc[picks]
