"""Integrators [docs/model.md §4, 5], chosen once from ``integrator.method``.

=============  ====================================================  ========
method         scheme                                                step
=============  ====================================================  ========
adaptive-phi   phi-rule, fixed-point iteration, step control (paper)  adaptive
fixed-phi      the same rule                                         dt0
euler          the phi-rule at phi = 0 (explicit forward Euler)      dt0
verlet         velocity Verlet (no B)                                dt0
boris          Boris pusher (kick, one rotation, kick)               dt0
respa          outer kicks of the near field, sub-stepped soft       displacement
               contacts, q E and B rotation (soft contacts only)     rule
=============  ====================================================  ========

Every integrator offers ``attempt(state, F, contacts, dt, where) -> Attempt`` and the
attributes ``adaptive``, ``contact_phi`` (the weight with which the end velocity moves
the positions), ``order`` (with friction and loads), ``iterations`` (fixed-point
iterations so far) and ``leave_out`` (force terms it integrates itself).
"""

from __future__ import annotations

from ..forces import ForceModel
from ..scene import Scene
from ..scene.tables import METHODS
from ..state import State
from .base import Attempt, SimulationError
from .control import StepControl, step_factor
from .kdk import Boris, Verlet
from .phi import PhiRule
from .respa import Respa


def make_integrator(scene: Scene, state: State):
    """(integrator, force model, step control) for the scene's method: the one place
    that reads ``integrator.method``."""
    g = scene.integrator
    method = g.method
    if method in ("adaptive-phi", "fixed-phi", "euler"):
        forces = ForceModel(scene, state, PhiRule.leave_out)
        phi = 0.0 if method == "euler" else g.phi
        integrator = PhiRule(scene, forces, adaptive=method == "adaptive-phi", phi=phi)
    elif method == "respa":
        forces = ForceModel(scene, state, Respa.leave_out)
        integrator = Respa(scene, forces)
    elif method in ("verlet", "boris"):
        cls = Verlet if method == "verlet" else Boris
        forces = ForceModel(scene, state, cls.leave_out)
        integrator = cls(scene, forces)
    else:  # the scene validates the name; this guards the registry against drift
        raise ValueError(f"integrator.method = {method!r}: allowed: {', '.join(METHODS)}")
    base = g.outer_dt if method == "respa" else g.dt0
    return integrator, forces, StepControl(g, integrator.adaptive, base, integrator.order)


__all__ = ["METHODS", "Attempt", "SimulationError", "StepControl", "make_integrator", "step_factor"]
