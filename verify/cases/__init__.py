"""The verification cases, one module per case; each has ``run(quick, overrides)``.

Order is the report's order. ``CASES`` maps a short name to the module.
"""

from __future__ import annotations

from importlib import import_module

NAMES = (
    "sliding",
    "spring_pair",
    "gyration",
    "collisions",
    "wall_impact",
    "stack",
    "ledger",
    "numerics",
    "cluster_rebound",
    "cluster_ensemble",
    "liggghts",
)


def get(name: str):
    """The case module called ``name`` (one of ``NAMES``)."""
    if name not in NAMES:
        raise KeyError(f"unknown case '{name}'; cases: " + ", ".join(NAMES))
    return import_module(f"{__name__}.{name}")
