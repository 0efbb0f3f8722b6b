"""docs/model.md §3, failure 4: three spheres stacked on the wall under E = 10^4 N/C.

Each sphere is pushed towards the wall by qE = 10^4 N; the contact impulses must carry
the load through the stack. Check (docs/model.md's own): the largest pair overlap over the
run and at the end, and the wall penetration, stay below 1 % of a radius with the
default settings; the stack stays at rest (speeds below 1e-3 m/s, i.e. a drift of
0.2 mm over the 0.2 s run). Units: radii, m/s.
"""

from __future__ import annotations

import numpy as np

from ..common import CaseResult, row, run_scene

WHY = "docs/model.md §3 failure 4: overlaps below 1 % of a radius with the default settings"


def run(quick: bool = True, overrides: dict | None = None) -> CaseResult:
    cr = CaseResult("stack", "Three stacked spheres under E = 10^4 N/C", "3 (failure 4)")
    res = run_scene("stack", {}, overrides)
    o = res.overlap
    speed = float(np.abs(res.velocities).max())
    cr.rows += [
        row(
            "stack: largest pair overlap during the run",
            0.0,
            o["run_max_pair_overlap"],
            0.01,
            kind="bound",
            units="radii",
            justification=WHY,
            section="3",
        ),
        row(
            "stack: largest pair overlap at the end",
            0.0,
            o["final_max_pair_overlap"],
            0.01,
            kind="bound",
            units="radii",
            justification=WHY,
            section="3",
        ),
        row(
            "stack: wall penetration during the run",
            0.0,
            o["run_max_wall_penetration"],
            0.01,
            kind="bound",
            units="radii",
            justification=WHY,
            section="3",
        ),
        row(
            "stack: largest speed at the end (at rest)",
            0.0,
            speed,
            1e-3,
            kind="bound",
            units="m/s",
            justification="a held stack does not move: 1e-3 m/s would drift 0.2 mm in 0.2 s",
            section="3",
        ),
    ]
    # an independent look at the overlaps from the final positions
    x = np.sort(res.positions[:, 0])
    gaps = np.diff(x) - 0.1
    cr.data = {
        "overlap": o,
        "steps": res.steps["accepted"],
        "rejected": res.steps["rejected"],
        "final_gaps_radii": (gaps / 0.05).tolist(),
        "contact_passes_mean": res.steps["contact_passes_mean"],
    }
    return cr
