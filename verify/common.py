"""Shared helpers of the verification cases: scenes, runs, rows and measurements.

A *row* is one checked quantity: ``name``, ``expected``, ``measured``, ``error``,
``tolerance``, ``passed``, a ``verdict`` (``passed``, ``failed`` or ``expected
limitation``), the one-line ``justification`` of the tolerance, the docs/model.md
``section``, and where there is one the ``rebound`` value of the same quantity.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

import solver
from solver.analysis import stop_time as stop_time  # re-exported for the cases
from solver.scene import apply_overrides, read_scene_dict, scene_from_dict

RHO = 2000.0
RADIUS = 0.05
#: mass (kg) of the reference sphere: rho 4/3 pi a^3 = 1.0472 kg [docs/model.md §7]
MASS = RHO * 4.0 / 3.0 * math.pi * RADIUS**3
#: the solver's defaults that the closed forms need [docs/model.md §7]
DT_MAX = 2.5e-3
SKIN = 1.0e-3


def mass_of(radius: float, density: float = RHO) -> float:
    """m = rho 4/3 pi a^3 (kg)."""
    return density * 4.0 / 3.0 * math.pi * radius**3


@dataclass
class CaseResult:
    """What one case module returns: rows, charts (file, title, reading) and raw data."""

    name: str
    title: str
    section: str
    rows: list[dict] = field(default_factory=list)
    charts: list[dict] = field(default_factory=list)
    data: dict = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    seconds: float = 0.0

    @property
    def passed(self) -> bool:
        return all(r["passed"] for r in self.rows)


def scene(
    base: str | dict, settings: dict[str, Any] | None = None, overrides: dict[str, Any] | None = None
) -> solver.Scene:
    """A validated scene: a preset name (or table dict), the case's settings, then the
    caller's ``overrides`` (applied last, so a wrong setting reaches the solver).

    A value ``None`` for a whole table (``{"near_field": None}``) switches it off.
    """
    data = read_scene_dict(base) if isinstance(base, str) else dict(base)
    for layer in (settings or {}, overrides or {}):
        if layer:
            data = apply_overrides(data, layer)
    return scene_from_dict(data)


def run_scene(base, settings=None, overrides=None) -> solver.RunResult:
    return solver.run(scene(base, settings, overrides))


def timed(fn, *args, **kwargs):
    t0 = time.perf_counter()
    out = fn(*args, **kwargs)
    return out, time.perf_counter() - t0


def finite(x) -> float | None:
    """A JSON-safe float (None for NaN/inf/None)."""
    if x is None:
        return None
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def row(
    name: str,
    expected,
    measured,
    tolerance: float,
    *,
    justification: str,
    section: str,
    kind: str = "relative",
    error: float | None = None,
    units: str = "",
    rebound=None,
    rebound_error: float | None = None,
    verdict: str | None = None,
    passed: bool | None = None,
    notes: str = "",
    extra: dict | None = None,
) -> dict:
    """One checked quantity.

    ``kind``: ``relative`` (error |measured/expected - 1|), ``absolute`` (|measured -
    expected|), ``bound`` (measured itself must not exceed the tolerance; expected is the
    ideal, usually 0), ``match`` (booleans or labels must be equal; error 0 or 1).
    A NaN or missing measurement fails.
    """
    if error is None:
        error = _error(kind, expected, measured)
    if passed is None:
        passed = error is not None and math.isfinite(error) and error <= tolerance
    if verdict is None:
        verdict = "passed" if passed else "failed"
    out = {
        "name": name,
        "expected": _plain(expected),
        "measured": _plain(measured),
        "error": finite(error),
        "error_kind": kind,
        "tolerance": tolerance,
        "passed": bool(passed),
        "verdict": verdict,
        "justification": justification,
        "section": section,
        "units": units,
    }
    if rebound is not None:
        out["rebound"] = _plain(rebound)
        out["rebound_error"] = (
            finite(rebound_error) if rebound_error is not None else finite(_error(kind, expected, rebound))
        )
    if notes:
        out["notes"] = notes
    if extra:
        out.update({k: _plain(v) for k, v in extra.items()})
    return out


def _error(kind: str, expected, measured) -> float | None:
    if measured is None:
        return math.inf
    if kind == "match":
        return 0.0 if measured == expected else 1.0
    try:
        m = float(measured)
    except (TypeError, ValueError):
        return math.inf
    if not math.isfinite(m):
        return math.inf
    if kind == "bound":
        return abs(m)
    e = float(expected)
    if kind == "absolute":
        return abs(m - e)
    return abs(m / e - 1.0) if e != 0.0 else abs(m)


def _plain(value):
    if isinstance(value, (np.floating, float)):
        return finite(value)
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, np.ndarray):
        return [_plain(v) for v in value.tolist()]
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    return value


def plain(value):
    """JSON-ready copy of nested data (NaN/inf -> None, numpy -> Python)."""
    return _plain(value)


# ---------------------------------------------------------------- measurements from traces


def observed_order(dts, errors) -> dict:
    """Least-squares slope of log(error) against log(dt), and the pairwise slopes."""
    dts = np.asarray(dts, float)
    errors = np.asarray(errors, float)
    ok = (errors > 0) & np.isfinite(errors)
    pair = [
        finite(math.log(errors[k] / errors[k + 1]) / math.log(dts[k] / dts[k + 1]))
        if ok[k] and ok[k + 1]
        else None
        for k in range(len(dts) - 1)
    ]
    if ok.sum() >= 2:
        slope = float(np.polyfit(np.log(dts[ok]), np.log(errors[ok]), 1)[0])
    else:
        slope = math.nan
    return {"fit": finite(slope), "pairwise": pair}


def coarse_warning(result) -> tuple[bool, float | None, str]:
    """(fired, recommended dt, text) of the run's friction-stop coarse-step warning."""
    for w in result.warnings:
        if "coarse step" in w and "friction" in w and "recommended dt_max <=" in w:
            try:
                rec = float(w.rsplit("<=", 1)[1].split()[0])
            except (IndexError, ValueError):
                rec = None
            return True, rec, w
    return False, None, ""
