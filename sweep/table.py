"""``python -m sweep table``: the results as a table a person can read (or as CSV).

Default view: one row per grid point (the replicas of a point grouped), the swept
parameters, the number of replicas done and a handful of figures of merit as
mean +- standard error over the done replicas, with units, fitted to 100 columns.
``replicas=True`` gives one row per replica (per point of the file); ``figures`` chooses
the figure columns (by the names below or any numeric column of ``sweep.load``);
``every=True`` shows every stored column, one row per replica. CSV output follows the
same view: the aggregated view writes ``<figure>_mean`` and ``<figure>_se`` per figure.

Figures beyond the stored columns (docs/model.md section 6):

* ``dep_fraction``: deposited particles (touching the wall at the end) / N;
* ``thickness``, ``dep_thickness``: distance of the mean x from the wall,
  facing (mean x - x_wall), of the remaining / deposited particles;
* ``removed_fraction``: particles that left the window / N;

with N = ``fom_count + fom_removed``, the number the scene started with.
"""

from __future__ import annotations

import io
import math
import os
import shutil
import sys
import textwrap
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from .frame import load, point_scenes, wall_geometry
from .grid import SweepError

WIDTH = 100
#: the default figure columns of the readable view
DEFAULT_FIGURES = ("fom_deposition_fraction", "dep_fraction", "thickness", "fom_std_x", "fom_mean_d")


@dataclass(frozen=True)
class Figure:
    header: str
    unit: str
    note: str


DERIVED = {
    "dep_fraction": Figure(
        "on wall", "-", "on wall: fraction of the N particles touching the wall at the end"
    ),
    "thickness": Figure(
        "thickness", "m", "thickness: distance of the mean x of the remaining particles from the wall"
    ),
    "dep_thickness": Figure(
        "dep thickness", "m", "dep thickness: distance of the mean x of the deposited particles from the wall"
    ),
    "removed_fraction": Figure("removed", "-", "removed: fraction of N that left the window"),
}

_FOM_NAMES = {
    "deposition_fraction": (
        "within d_tar",
        "-",
        "within d_tar: fraction of the N particles within d_tar of the target axis",
    ),
    "mean_x": ("mean x", "m", ""),
    "var_x": ("var x", "m^2", ""),
    "std_x": ("std x", "m", ""),
    "mean_d": ("mean d", "m", "d: radial distance from the target axis"),
    "var_d": ("var d", "m^2", ""),
    "std_d": ("std d", "m", ""),
    "skew_x": ("skew x", "-", ""),
    "kurt_x": ("kurt x", "-", ""),
    "skew_d": ("skew d", "-", ""),
    "kurt_d": ("kurt d", "-", ""),
    "count": ("count", "-", ""),
    "removed": ("removed", "-", ""),
    "d_tar": ("d_tar", "m", ""),
}

_UNITS = {
    "E_x": "N/C",
    "E_y": "N/C",
    "E_z": "N/C",
    "B_x": "T",
    "B_y": "T",
    "B_z": "T",
    "restitution_v_star": "m/s",
    "steps_dt_min": "s",
    "steps_dt_max": "s",
    "t_end": "s",
    "wall_time_s": "s",
    "finished": "s",
    "run_max_pair_overlap": "radii",
    "final_max_pair_overlap": "radii",
    "run_max_wall_penetration": "radii",
}


def figure_info(name: str) -> Figure:
    """Header, unit and footnote of a figure column."""
    if name in DERIVED:
        return DERIVED[name]
    for prefix, who in (("fom_", ""), ("dep_", "dep ")):
        if name.startswith(prefix) and name[len(prefix) :] in _FOM_NAMES:
            header, unit, note = _FOM_NAMES[name[len(prefix) :]]
            if who and note:
                note = "dep " + note
            return Figure(who + header, unit, note)
    return Figure(name, _UNITS.get(name, "-" if name.startswith("steps_") else ""), "")


# ---------------------------------------------------------------- numbers as text


def number(v) -> str:
    """One value to 4 significant digits (integers as integers, "-" for missing)."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-" if v is None or math.isnan(v) else ("inf" if v > 0 else "-inf")
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        v = float(v)
        if v == int(v) and abs(v) < 1e6:
            return str(int(v))
        if 1e-3 <= abs(v) < 1e6:
            return f"{v:.4g}"
        return f"{v:.3e}"
    return str(v)


def _se_decimals(se: float) -> int:
    """Decimals that give the error two significant digits when it starts with 1 or 2, one
    otherwise (0.012 -> 3, 0.0088 -> 3, 0.32 -> 1)."""
    exp = int(math.floor(math.log10(se)))
    lead = int(se / 10**exp + 1e-9)
    return max(0, (1 if lead < 3 else 0) - exp)


def mean_se(mean: float, se: float, n: int) -> tuple[str, str]:
    """(mean, standard error) as text at the precision the error allows: the error to one
    or two significant digits (two when it starts with 1 or 2), the mean to the same
    decimal place. One replica, or an error of zero: the mean alone (4 significant
    digits) and an empty error."""
    if not math.isfinite(mean):
        return "-", ""
    if n < 2 or not math.isfinite(se) or se <= 0.0:
        return number(mean), ""
    scale = max(abs(mean), se)
    if scale >= 1e6 or scale < 1e-3:  # scientific, with a common exponent
        exp = int(math.floor(math.log10(scale)))
        m, s = mean / 10**exp, se / 10**exp
        decimals = min(_se_decimals(s), 6)
        return f"{m:.{decimals}f}e{exp:+03d}", f"{se:.1e}"
    decimals = _se_decimals(se)
    # at most 5 significant digits of the mean; an error below that shows as its own power
    most = max(0, 4 - int(math.floor(math.log10(abs(mean))))) if mean != 0.0 else decimals
    if decimals > most:
        return f"{mean:.{most}f}", f"{se:.0e}"
    return f"{mean:.{decimals}f}", f"{se:.{decimals}f}"


# ---------------------------------------------------------------- the frame and its parameters


def parameter_columns(frame: pd.DataFrame) -> list[str]:
    """The swept parameters: the columns between ``replica`` and ``status`` (the results
    table keeps the axis columns there, in the sweep's order)."""
    cols = list(frame.columns)
    try:
        return cols[cols.index("replica") + 1 : cols.index("status")]
    except ValueError:
        return []


def with_derived(frame: pd.DataFrame, path: str | Path) -> pd.DataFrame:
    """``frame`` with the derived figures (module docstring) added as columns."""
    out = frame.copy()
    n = out["fom_count"] + out["fom_removed"]
    out["dep_fraction"] = out["dep_count"] / n
    out["removed_fraction"] = out["fom_removed"] / n
    _fill_fields(out, path)
    geo = wall_geometry(path, out)
    out["thickness"] = geo["wall_facing"] * (out["fom_mean_x"] - geo["wall_x"])
    out["dep_thickness"] = geo["wall_facing"] * (out["dep_mean_x"] - geo["wall_x"])
    return out


def _fill_fields(frame: pd.DataFrame, path: str | Path) -> None:
    """E or B of points that do not set them (a list of [[points]]): the base scene's."""
    for axis in ("E", "B"):
        keys = [f"{axis}_{c}" for c in "xyz"]
        if not all(k in frame for k in keys):
            continue
        unset = ~np.isfinite(frame[keys].to_numpy(float)).all(axis=1)
        if not unset.any():
            continue
        scenes = point_scenes(path)
        for row in np.nonzero(unset)[0]:
            scene = scenes.get(int(frame["index"].iloc[row]))
            if scene is not None:
                field = scene.field
                value = (field.E if axis == "E" else field.B) if field is not None else (0.0, 0.0, 0.0)
                frame.iloc[row, [frame.columns.get_loc(k) for k in keys]] = [float(v) for v in value]


def _direction(vectors: np.ndarray) -> np.ndarray | None:
    """The common direction of non-negative multiples of one vector (rows), or None."""
    rows = vectors[np.all(np.isfinite(vectors), axis=1)]
    nonzero = rows[np.linalg.norm(rows, axis=1) > 0]
    if nonzero.size == 0:
        return np.array([1.0, 0.0, 0.0]) if rows.size else None
    u = nonzero[0] / np.linalg.norm(nonzero[0])
    if np.allclose(nonzero - np.outer(nonzero @ u, u), 0.0, atol=1e-12) and np.all(nonzero @ u > 0):
        return u
    return None


def _vector_text(v) -> str:
    return "(" + ", ".join(number(float(x)) for x in v) + ")"


def parameter_view(frame: pd.DataFrame, params: list[str]) -> tuple[list, list[str]]:
    """The swept parameters as display columns [(header, unit, texts)] and their notes."""
    cols: list[tuple[str, str, list[str]]] = []
    notes: list[str] = []
    done = set()
    for name in params:
        if name in done:
            continue
        axis = name[:1]
        if name in ("E_x", "B_x") and all(f"{axis}_{c}" in params for c in "yz"):
            keys = [f"{axis}_{c}" for c in "xyz"]
            done.update(keys)
            vec = frame[keys].to_numpy(float)
            unit = "N/C" if axis == "E" else "T"
            u = _direction(vec)
            if u is not None:
                mag = np.linalg.norm(vec, axis=1)
                cols.append((f"|{axis}|", unit, [number(m) if np.isfinite(m) else "-" for m in mag]))
                if not np.allclose(u, [1.0, 0.0, 0.0]) or axis == "B":
                    notes.append(f"{axis} along {_vector_text(np.round(u, 6))}")
            else:
                texts = ["-" if not np.all(np.isfinite(v)) else _vector_text(v) for v in vec]
                cols.append((axis, unit, texts))
            continue
        if name == "restitution_law":
            keys = ["restitution_law", "restitution_e0", "restitution_e_min", "restitution_v_star"]
            done.update(keys)
            texts = []
            for law, e0, emin, vstar in frame[keys].itertuples(index=False):
                if law == "constant":
                    texts.append(number(e0))
                elif law:
                    texts.append(f"{number(e0)}/{number(emin)}/{number(vstar)}")
                else:
                    texts.append("-")
            cols.append(("restitution", "-", texts))
            notes.append(
                "restitution: a constant coefficient e, or the law e = max(e0 (1 - dv/v*), e_min) "
                "as e0/e_min/v* (v* in m/s)"
            )
            continue
        done.add(name)
        header = name.rsplit(".", 1)[-1]
        cols.append(
            (header, _UNITS.get(name, ""), [number(v) if not isinstance(v, str) else v for v in frame[name]])
        )
        if header != name:
            notes.append(f"{header}: {name}")
    if any("-" in texts for _, _, texts in cols):
        notes.append("-: a value the point does not set (the base scene's)")
    return cols, notes


# ---------------------------------------------------------------- views


def resolve_figures(frame: pd.DataFrame, names: list[str] | None) -> list[str]:
    """The figure columns to show: ``names`` (checked) or the defaults."""
    if not names:
        return [f for f in DEFAULT_FIGURES if f in frame.columns]
    numeric = [c for c in frame.columns if pd.api.types.is_numeric_dtype(frame[c])]
    bad = [n for n in names if n not in numeric]
    if bad:
        fom = sorted(k[4:] for k in frame.columns if k.startswith("fom_"))
        raise SweepError(
            f"--columns {','.join(bad)}: not a figure of this file; allowed: "
            f"{', '.join(DERIVED)}, fom_<x> and dep_<x> for x in {', '.join(fom)}, "
            f"or any numeric column of --all"
        )
    return list(names)


@dataclass
class View:
    """A table ready to print: columns (header, unit, texts, align), notes, a title line."""

    title: str
    columns: list
    notes: list
    data: pd.DataFrame  # what --csv writes


def _summary_line(frame: pd.DataFrame, path: str | Path, groups: int | None) -> str:
    done = frame[frame["status"] == "done"]
    name = Path(path).name
    bits = [f"{name}: {len(frame)} points, {len(done)} done"]
    if groups is not None:
        bits[0] += f"; {groups} grid points x {frame['replica'].nunique()} replicas"
    if not done.empty:
        n = (done["fom_count"] + done["fom_removed"]).unique()
        bits.append(
            "N = "
            + (
                "/".join(number(v) for v in sorted(n))
                if len(n) < 4
                else f"{number(n.min())}-{number(n.max())}"
            )
        )
        t = done["t_end"].unique()
        bits.append(
            ("duration " + number(t[0]) + " s")
            if len(t) == 1
            else f"duration {number(t.min())}-{number(t.max())} s"
        )
        d = done["fom_d_tar"].unique()
        bits.append(
            ("d_tar = " + number(d[0]) + " m")
            if len(d) == 1
            else f"d_tar {number(d.min())}-{number(d.max())} m"
        )
    return "; ".join(bits)


def grouped_view(frame: pd.DataFrame, path: str | Path, figures: list[str]) -> View:
    """One row per grid point: parameters, replicas done, figures as mean +- SE."""
    params = parameter_columns(frame)
    keys = params or ["index"]
    order = frame.groupby(keys, dropna=False, sort=False)
    rows = []
    for _, g in order:
        ok = g[g["status"] == "done"]
        rec = {k: g[k].iloc[0] for k in params}
        rec["done"] = len(ok)
        rec["points"] = len(g)
        for f in figures:
            vals = ok[f].to_numpy(float)
            vals = vals[np.isfinite(vals)]
            rec[f + "_mean"] = float(vals.mean()) if vals.size else math.nan
            rec[f + "_se"] = float(vals.std(ddof=1) / math.sqrt(vals.size)) if vals.size > 1 else math.nan
            rec[f + "_n"] = int(vals.size)
        rows.append(rec)
    data = pd.DataFrame(rows)
    pcols, notes = parameter_view(data, params)
    cols = [(h, u, t, "right") for h, u, t in pcols]
    partial = (data["done"] < data["points"]).any()
    cols.append(
        (
            "n",
            "",
            [f"{d}/{p}" if partial else str(d) for d, p in zip(data["done"], data["points"], strict=True)],
            "right",
        )
    )
    for f in figures:
        info = figure_info(f)
        pairs = [
            mean_se(m, s, n)
            for m, s, n in zip(data[f + "_mean"], data[f + "_se"], data[f + "_n"], strict=True)
        ]
        cols.append((info.header, info.unit, pairs, "pm"))
        if info.note:
            notes.append(info.note)
    notes.insert(0, "mean ± standard error over the n replicas done (seeds)")
    if partial:
        notes.append("n = done/planned: `--replicas` shows the points that failed or are still to run")
    data = data.drop(columns=[f + "_n" for f in figures])
    return View(_summary_line(frame, path, len(data)), cols, notes, data)


def replica_view(frame: pd.DataFrame, path: str | Path, figures: list[str]) -> View:
    """One row per point of the file (replica): id, seed, status, parameters, figures."""
    params = parameter_columns(frame)
    pcols, notes = parameter_view(frame, params)
    cols = [
        ("index", "", [str(i) for i in frame["index"]], "right"),
        ("point_id", "", list(frame["point_id"]), "left"),
        ("seed", "", [str(s) for s in frame["seed"]], "right"),
        ("status", "", list(frame["status"]), "left"),
    ]
    cols += [(h, u, t, "right") for h, u, t in pcols]
    for f in figures:
        info = figure_info(f)
        cols.append((info.header, info.unit, [number(v) for v in frame[f]], "right"))
        if info.note:
            notes.append(info.note)
    failed = frame[frame["status"] != "done"]
    for _, r in failed.head(5).iterrows():
        if r["message"]:
            notes.append(f"point {r['index']} ({r['status']}): {r['message']}")
    keep = ["index", "point_id", *params, "seed", "status", *figures]
    return View(_summary_line(frame, path, None), cols, notes, frame[keep])


def every_view(frame: pd.DataFrame, path: str | Path) -> View:
    """Every stored column, one row per point."""
    cols = []
    for c in frame.columns:
        unit = figure_info(c).unit if c not in ("index", "seed", "replica", "rank", "attempts") else ""
        texts = [v if isinstance(v, str) else number(v) for v in frame[c]]
        cols.append((c, unit, texts, "left" if frame[c].dtype == object else "right"))
    return View(
        _summary_line(frame, path, None),
        cols,
        ["units of the columns in the second header line; docs/model.md §6 defines the figures"],
        frame,
    )


# ---------------------------------------------------------------- rendering


def _cell_width(col, pm: str = " ± ") -> int:
    header, unit, texts, align = col
    if align == "pm":
        wm = max((len(m) for m, _ in texts), default=1)
        ws = max((len(s) for _, s in texts), default=0)
        body = wm + (len(pm) + ws if ws else 0)
    else:
        body = max((len(t) for t in texts), default=1)
    return max(len(header), len(f"[{unit}]") if unit else 0, body)


def _total(cols, gap: str, pm: str) -> int:
    return sum(_cell_width(c, pm) for c in cols) + len(gap) * (len(cols) - 1)


def render(view: View, width: int | None = WIDTH) -> str:
    """The view as text, at most ``width`` columns (figure columns beyond it are left out
    and named in a note); ``width=None``: no limit."""
    cols = list(view.columns)
    notes = list(view.notes)
    gap = "  "
    dropped = []
    pm = " ± "
    if width is not None and _total(cols, gap, pm) > width:
        pm = "±"  # compact before leaving columns out
    if width is not None:
        while len(cols) > 1 and _total(cols, gap, pm) > width and cols[-1][3] == "pm":
            dropped.insert(0, cols.pop()[0])
    if dropped:
        notes.append(
            f"left out to fit {width} columns: {', '.join(dropped)} (choose with --columns, or --csv)"
        )
    widths = [_cell_width(c, pm) for c in cols]
    n_rows = len(cols[0][2]) if cols else 0

    def line(cells):
        return gap.join(cells).rstrip()

    def aligned(text, col, w):
        return text.ljust(w) if col[3] == "left" else text.rjust(w)

    heads = [aligned(c[0], c, w) for c, w in zip(cols, widths, strict=True)]
    units = [aligned(f"[{c[1]}]" if c[1] else "", c, w) for c, w in zip(cols, widths, strict=True)]
    out = [view.title, "", line(heads)]
    if any(c[1] for c in cols):
        out.append(line(units))
    out.append(line(["-" * w for w in widths]))
    for k in range(n_rows):
        cells = []
        for (_, _, texts, align), w in zip(cols, widths, strict=True):
            if align == "pm":
                wm = max(len(m) for m, _ in texts)
                ws = max(len(s) for _, s in texts)
                m, s = texts[k]
                cell = m.rjust(wm) + ((pm + s.ljust(ws)) if s else (" " * (len(pm) + ws) if ws else ""))
                cells.append(cell.rjust(w))
            elif align == "left":
                cells.append(texts[k].ljust(w))
            else:
                cells.append(texts[k].rjust(w))
        out.append(line(cells))
    if notes:
        out.append("")
        wrap = width or WIDTH
        for note in dict.fromkeys(notes):
            out += textwrap.wrap(note, wrap, initial_indent="* ", subsequent_indent="  ")
    return "\n".join(out) + "\n"


def to_csv(view: View) -> str:
    buf = io.StringIO()
    view.data.to_csv(buf, index=False, float_format="%.10g")
    return buf.getvalue()


def emit(text: str) -> None:
    """Write to stdout; a reader that went away (``| head``) ends the output quietly."""
    try:
        sys.stdout.write(text)
        sys.stdout.flush()
    except BrokenPipeError:
        # Python would report the pipe again when it flushes stdout at exit
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())


def table(
    path: str | Path,
    csv: bool = False,
    every: bool = False,
    replicas: bool = False,
    columns: list[str] | None = None,
    width: int | None = None,
) -> str:
    """The text (or CSV) ``python -m sweep table`` prints."""
    frame = load(path)
    if frame.empty:
        return "" if csv else "(no finished points yet)\n"
    frame = with_derived(frame, path)
    if every:
        view = every_view(frame, path)
    else:
        figures = resolve_figures(frame, columns)
        view = (replica_view if replicas else grouped_view)(frame, path, figures)
    if csv:
        return to_csv(view)
    if width is None:
        width = WIDTH
        if sys.stdout.isatty():
            width = min(WIDTH, shutil.get_terminal_size((WIDTH, 24)).columns)
    return render(view, None if every else width)
