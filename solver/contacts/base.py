"""The contact-model interface [docs/model.md §3, 4, 10].

A contact model is chosen once from the scene (``contact.rule``; ``solver/contacts``
maps the name to the class) and the step loop talks to it through four calls:

* ``resolve(state, A, dt, t, phi) -> ContactImpulses``: the contacts of a step attempt
  from the start state ("collide, then stream"), given the smooth accelerations
  A = F/m (3, N) at the start, the step dt and the weight phi with which the end
  velocity moves the positions (0.5 for Verlet and Boris);
* ``commit(impulses)``: the attempt was accepted, remember what it needs to
  (rejected attempts leave no trace);
* ``reset(state)``: the particle set changed (removal compacts the arrays);
* ``overlaps(state) -> (largest, mean, count)``: pair overlaps as fractions of the radius.

Impulse models (the split rule, the paper's rule) return per-particle impulses that the
integrator applies: J_imp (3, N) streams as a velocity jump, J_load (3, N) enters like a
force with weight phi (docs/model.md §4). A model of another kind (soft contacts with
sub-stepping, docs/model.md §10) is a new module with the same four calls and a force in
place of the impulses, not a branch inside these.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from ..state import State


@dataclass
class ContactImpulses:
    """What one step attempt's contacts give the integrator, and what to keep.

    ``J_imp``, ``J_load``: impulses per particle (3, N) in N s. ``ci``/``cj`` the
    contacts (j = -1 the wall), ``count`` their number, ``impacts`` those that rebound,
    ``passes``/``capped`` the solver's passes and unconverged solves, ``stops`` the
    friction stops of the step as (slide duration in s, steps, distance in radii), ``memory`` the state
    the model keeps if the attempt is accepted (model-specific); ``closing_rate`` and
    ``slide_dt`` feed the step limits (``integrators/control.py``).
    """

    J_imp: np.ndarray
    J_load: np.ndarray
    count: int = 0
    impacts: int = 0
    passes: int = 0
    capped: int = 0
    rounds: int = 0
    stops: list = field(default_factory=list)
    ci: np.ndarray | None = None
    cj: np.ndarray | None = None
    memory: object | None = None
    #: the largest closing speed over radius of the step's contacts (1/s) and the largest
    #: step that resolves its slides' stops (s): what the physical step limits need
    closing_rate: float = 0.0
    slide_dt: float = math.inf

    @classmethod
    def none(cls, count: int) -> ContactImpulses:
        """No contacts: zero impulses for ``count`` particles."""
        z = np.zeros((3, count))
        return cls(J_imp=z, J_load=z)


class ContactModel(Protocol):
    """The four calls the step loop makes (see the module docstring)."""

    detect_seconds: float
    solve_seconds: float

    def resolve(self, state: State, A: np.ndarray, dt: float, t: float, phi: float) -> ContactImpulses: ...

    def commit(self, impulses: ContactImpulses) -> None: ...

    def reset(self, state: State) -> None: ...

    def overlaps(self, state: State) -> tuple[float, float, int]: ...
