"""Kick-drift-kick integrators [docs/model.md §5]: velocity Verlet and the Boris pusher.

With h = dt/2, from the accepted state with force F^L (contacts first: v+ = v^L + J_imp/m,
the load impulse J_load split over the two kicks like a force):

    Verlet:  v- = v+ + (h F^L + J_load/2)/m;   r' = r + dt v-;
             v' = v- + (h F(r') + J_load/2)/m
    Boris:   v- = v+ + (h F^L + J_load/2)/m;   v^ = rotate(v-, q B dt/m);
             r' = r + dt (v- + v^)/2;           v' = v^ + (h F(r') + J_load/2)/m

Boris is the standard pusher: one rotation per step (the Cayley rotation by
2 atan(q |B| dt / (2m))) between two half kicks. In uniform fields its velocity map is
the implicit midpoint rule, so |v_perp - v_d| (v_d = E x B / |B|^2) is kept to round-off
at any step, and the chord-averaged drift puts the orbit on a circle of the exact
gyration radius. Without B both reduce to velocity Verlet. Both are second order and
explicit (one force evaluation per step, reused at the next step's start).
"""

from __future__ import annotations

import numpy as np

from ..contacts.base import ContactImpulses
from ..forces import ForceModel
from ..kernels import integrate as ki
from ..scene import Scene
from ..state import State
from .base import Attempt


class KickDriftKick:
    """Velocity Verlet (``verlet``; the scene refuses B) and Boris (``boris``)."""

    leave_out: tuple[str, ...] = ()
    adaptive = False
    contact_phi = 0.5
    order = 2
    iterations = 0
    rotate = False

    def __init__(self, scene: Scene, forces: ForceModel):
        self.forces = forces
        field = scene.field
        self.B = tuple(field.B) if field is not None else (0.0, 0.0, 0.0)
        self.rotating = self.rotate and any(self.B)
        self._mask = np.ones(0)

    def attempt(
        self, state: State, F: np.ndarray, contacts: ContactImpulses, dt: float, where: str
    ) -> Attempt:
        inv_m = state.inv_mass
        V = state.V + contacts.J_imp * inv_m
        V_jump = V.copy()
        ki.kick(V, F, contacts.J_load, inv_m, 0.5 * dt, 0.5)
        R_new = np.empty_like(state.R)
        if self.rotating:
            V_before = V.copy()
            bx, by, bz = self.B
            ki.boris_rotate(V, state.charge, inv_m, bx, by, bz, dt)
            ki.drift_mean(state.R, V_before, V, dt, R_new)
        else:
            ki.drift(state.R, V, dt, R_new)
        if self._mask.size != state.count:
            self._mask = np.ones(state.count)
        self.forces.field_mask(R_new, self._mask)
        F_new = np.empty_like(F)
        self.forces.evaluate(R_new, V, self._mask, F_new)
        ki.kick(V, F_new, contacts.J_load, inv_m, 0.5 * dt, 0.5)
        return Attempt(dt=dt, R=R_new, V=V, V_jump=V_jump, contacts=contacts, F_end=F_new)


class Verlet(KickDriftKick):
    pass


class Boris(KickDriftKick):
    #: Boris turns v about B itself: the force sum leaves q v x B out
    leave_out = ("magnetic",)
    rotate = True
