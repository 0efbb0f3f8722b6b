"""The studies of the report: convergence, stability, work-precision.

Each module has ``run(quick) -> dict`` (JSON-ready data: the measured numbers and what
they mean) and is charted by ``verify.plots``.
"""

NAMES = ("convergence", "stability", "work_precision")
