"""Charts of a sweep: figures of merit against |E| and deposits seen from the wall (PNG)."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np

from .frame import load

FIGURES = (
    ("fom_deposition_fraction", "deposition fraction (d <= d_tar) [-]"),
    ("fom_mean_x", "layer thickness: mean x [m]"),
    ("fom_var_x", "spread of the layer: var x [m^2]"),
    ("fom_mean_d", "mean radial distance d [m]"),
    ("fom_var_d", "var d [m^2]"),
    ("dep_count", "deposited particles (touching the wall) [-]"),
)


def _group_label(row, columns) -> str:
    parts = []
    if "B_x" in columns:
        b = np.array([row["B_x"], row["B_y"], row["B_z"]])
        parts.append(f"|B| = {np.linalg.norm(b):g} T")
    if "restitution_law" in columns:
        if row["restitution_law"] == "constant":
            parts.append(f"e = {row['restitution_e0']:g}")
        else:
            parts.append(f"e0 = {row['restitution_e0']:g}, e_min = {row['restitution_e_min']:g}, "
                         f"v* = {row['restitution_v_star']:g}")
    others = [c for c in columns if "." in c]
    parts += [f"{c} = {row[c]}" for c in others]
    return ", ".join(parts) or "all points"


def plot_results(path: str | Path, out: str | Path, points: list[str] | None = None) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    frame = load(path)
    done = frame[frame["status"] == "done"].copy()
    written: list[Path] = []
    if done.empty:
        return written
    columns = list(done.columns)
    if "E_x" in columns:
        done["E_mag"] = np.linalg.norm(done[["E_x", "E_y", "E_z"]].to_numpy(), axis=1)
    else:
        done["E_mag"] = 0.0
    done["group"] = [_group_label(r, columns) for _, r in done.iterrows()]
    fig, axes = plt.subplots(2, 3, figsize=(15, 8.5))
    for ax, (key, label) in zip(axes.flat, FIGURES, strict=True):
        for group, rows in done.groupby("group", sort=True):
            stats = rows.groupby("E_mag")[key].agg(["mean", "std", "count"]).reset_index()
            err = (stats["std"] / np.sqrt(stats["count"])).fillna(0.0)
            ax.errorbar(stats["E_mag"], stats["mean"], yerr=err, marker="o", capsize=3, label=group)
        ax.set_xscale("symlog", linthresh=1.0)
        ax.set_xlabel("|E| [N/C]")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, 0.955), ncol=min(len(labels), 3),
               fontsize=9)
    fig.suptitle(f"{Path(path).name}: figures of merit against the field (mean over replicas; error bars: "
                 f"standard error)", y=0.995, fontsize=11)
    fig.tight_layout(rect=(0, 0, 1, 0.9))
    target = out / "figures_of_merit.png"
    fig.savefig(target, dpi=110)
    plt.close(fig)
    written.append(target)

    chosen = _choose(done, points)
    with h5py.File(path, "r", locking=False) as f:
        d_tar = float(done["fom_d_tar"].iloc[0]) if "fom_d_tar" in done else 2.0
        n = len(chosen)
        cols = min(n, 3)
        rows = (n + cols - 1) // cols
        fig, axes = plt.subplots(rows, cols, figsize=(4.6 * cols, 4.4 * rows), squeeze=False)
        for ax, (_, row) in zip(axes.flat, chosen.iterrows(), strict=False):
            start, count = int(row["positions_offset"]), int(row["positions_count"])
            pos = f["positions"][start:start + count]
            sc = ax.scatter(pos[:, 1], pos[:, 2], c=pos[:, 0], s=6, cmap="viridis")
            ax.add_patch(plt.Circle((0, 0), d_tar, fill=False, ls="--", color="k", lw=0.8))
            ax.set_aspect("equal")
            lim = max(float(np.abs(pos[:, 1:]).max()) * 1.05, d_tar * 1.1)
            ax.set_xlim(-lim, lim)
            ax.set_ylim(-lim, lim)
            ax.set_xlabel("y [m]")
            ax.set_ylabel("z [m]")
            ax.set_title(f"|E| = {row['E_mag']:g} N/C, {row['group']}\nseed {row['seed']}, "
                         f"deposition fraction {row['fom_deposition_fraction']:.3f}", fontsize=9)
            fig.colorbar(sc, ax=ax, label="x [m] (wall at the largest x)", shrink=0.8)
        for ax in list(axes.flat)[n:]:
            ax.axis("off")
        fig.suptitle("final positions seen from the wall (dashed: d_tar)", fontsize=11)
        fig.tight_layout()
        target = out / "deposits.png"
        fig.savefig(target, dpi=110)
        plt.close(fig)
        written.append(target)
    return written


def _choose(done, points):
    if points:
        keys = set(points)
        pick = done[done["point_id"].isin(keys) | done["index"].astype(str).isin(keys)]
        if pick.empty:
            from .grid import SweepError

            raise SweepError(f"--points {' '.join(points)}: none of them is a done point of this sweep")
        return pick
    first = done[done["replica"] == done["replica"].min()]
    order = first.sort_values("E_mag")
    step = max(1, len(order) // 6)
    return order.iloc[::step].head(6)
