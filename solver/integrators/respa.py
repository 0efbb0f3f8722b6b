"""Multiple time stepping for soft contacts (``respa``) [docs/model.md §10].

r-RESPA (Tuckerman, Berne and Martyna 1992) with two levels. The slow forces (the near
field, its augmentation, springs) act at the outer step dt; the fast ones (soft pair and
wall contacts, q E inside its region, the rotation about B) in n velocity-Verlet
sub-steps of length h = dt/n <= dt_c (``contacts/soft.py``):

    v += dt/2 F_slow(r)/m;   n sub-steps of the fast forces;   v += dt/2 F_slow(r')/m

Second order in dt and h, symplectic without damping, explicit (one slow evaluation per
outer step, reused at the next). The outer step is limited by the displacement it allows
while particles move fast: dt <= ``outer_displacement`` a_min / v_max (the near field
changes on the scale of the gaps), and by ``outer_dt`` (1e-4 s: an outer kick is a
velocity jump F_slow dt / (2m) that resting contacts must absorb; at 2.5e-3 s the near
field kicked deposits and a spring slid a pair that static friction must hold). q E is
in the sub-steps because a force that presses particles into their contacts must be
(docs/model.md §10: in an outer kick it kicked the deposit off the wall every step).
"""

from __future__ import annotations

import math

import numpy as np

from ..contacts.base import ContactImpulses
from ..forces import ForceModel
from ..kernels import integrate as ki
from ..scene import Scene
from ..state import State
from .base import Attempt


class Respa:
    """Outer kick, sub-stepped contacts, outer kick; needs ``contact.model = "soft"``."""

    #: the fast forces, integrated in the sub-steps by the soft contact model
    leave_out = ("electric", "magnetic", "wall_penalty")
    adaptive = False
    contact_phi = 0.5
    order = 2
    iterations = 0

    def __init__(self, scene: Scene, forces: ForceModel):
        self.g = scene.integrator
        self.forces = forces
        self.contacts = None  # the soft contact model, attached by the step loop
        self._mask = np.ones(0)

    def step_limit(self, state: State) -> float:
        """The outer step allowed by the displacement rule (s)."""
        if not state.count:
            return math.inf
        v_max = float(np.sqrt((state.V**2).sum(axis=0)).max())
        if v_max <= 0.0:
            return math.inf
        return self.g.outer_displacement * float(state.radius.min()) / v_max

    def attempt(
        self, state: State, F: np.ndarray, contacts: ContactImpulses, dt: float, where: str
    ) -> Attempt:
        inv_m = state.inv_mass
        V = state.V.copy()
        zero = np.zeros_like(F)
        ki.kick(V, F, zero, inv_m, 0.5 * dt, 0.0)
        R = state.R.copy()
        work = self.contacts.advance(state, R, V, dt)
        if self._mask.size != state.count:
            self._mask = np.ones(state.count)
        self.forces.field_mask(R, self._mask)
        F_new = np.empty_like(F)
        self.forces.evaluate(R, V, self._mask, F_new)
        ki.kick(V, F_new, zero, inv_m, 0.5 * dt, 0.0)
        return Attempt(dt=dt, R=R, V=V, V_jump=state.V, contacts=contacts, F_end=F_new, contact_work=work)
