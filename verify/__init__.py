"""Verification of the solver against closed forms, REBOUND and its own refinements.

``python -m verify report --out DIR [--quick]`` runs every case of ``verify.cases``
(each: a scene through the solver's real code paths, an exact or reference answer, a
measured error, a tolerance with its justification, a verdict) and the studies of
``verify.studies`` (convergence, stability, work-precision), and writes
``DIR/index.html``, ``DIR/report.md``, ``DIR/results.json`` and the PNG charts.

Every case function takes ``quick`` and ``overrides`` (a dict of dotted scene keys
applied last to every solver scene of the case, e.g. ``{"contact.friction_dynamic":
0.09}``), so a deliberately wrong setting can be shown to make the matching case fail.
The expected values always come from the case's nominal parameters, never from the
overridden scene.
"""

__all__ = ["cases", "studies"]
