"""The generalized trapezoidal (phi) rule with fixed-point iteration [docs/model.md §4].

From step L to L+1, smooth forces implicit with weight phi, contact impulses explicit:

    split (default):  v+ = v^L + J_imp/m
                      v^(L+1) = v+ + J_load/m + dt/m (phi F^(L+1) + (1 - phi) F^L)
                      r^(L+1) = r^L + dt (phi v^(L+1) + (1 - phi) v+)
    paper (eq. 4.2):  the whole impulse as a jump that streams only with weight phi.

phi = 0 is forward Euler (explicit: one evaluation, no iteration), phi = 1 backward
Euler, phi = 1/2 the trapezoidal rule. F^(L+1) depends on r^(L+1) and, through q v x B,
on v^(L+1): Jacobi fixed-point iteration, with the error measure

    err_K = sum_i |r_i^K - r_i^(K-1)| / max(sum_i |r_i^K - r_i^L|, floor),

floor = ``ERROR_FLOOR`` radii per particle (a deposit at rest has no travel). The first
guess is an explicit predictor (``predictor = "explicit"``) or r^L (``"none"``, the
paper's). Adaptive: at most K_d iterations, then the step control decides. Fixed step:
up to ``max_iterations``, and an iteration that does not converge ends the run.
"""

from __future__ import annotations

import math

import numpy as np

from ..contacts.base import ContactImpulses
from ..forces import ForceModel
from ..kernels import integrate as ki
from ..scene import Scene
from ..state import State
from .base import Attempt, SimulationError

EPS = np.finfo(float).eps
#: floor of the error measure's denominator, per particle, in units of its radius
ERROR_FLOOR = 1.0e-3


class PhiRule:
    """``adaptive-phi``, ``fixed-phi`` and ``euler`` (phi = 0)."""

    leave_out: tuple[str, ...] = ()

    def __init__(self, scene: Scene, forces: ForceModel, adaptive: bool, phi: float):
        self.g = scene.integrator
        self.forces = forces
        self.adaptive = adaptive
        self.phi = phi
        #: the weight with which the end velocity moves the positions (the contact
        #: solver's re-detection uses the same motion)
        self.contact_phi = phi
        self.iterations = 0
        self._mask = np.ones(0)

    @property
    def order(self) -> int:
        """Order of accuracy with friction and loads: 2 only for the trapezoidal rule with
        the split entry (docs/model.md §4: the paper's entry makes the slide error first order)."""
        return 2 if self.phi == 0.5 and self.g.impulse_entry == "split" else 1

    def attempt(
        self, state: State, F: np.ndarray, contacts: ContactImpulses, dt: float, where: str
    ) -> Attempt:
        g = self.g
        phi = self.phi
        inv_m = state.inv_mass
        if g.impulse_entry == "split":
            V_stream = state.V + contacts.J_imp * inv_m
            W = V_stream + contacts.J_load * inv_m
            V_jump = V_stream
        else:
            V_stream = state.V
            W = state.V + (contacts.J_imp + contacts.J_load) * inv_m
            V_jump = W
        if phi == 0.0 or g.predictor == "explicit":
            V_k = W + dt * F * inv_m
            R_k = state.R + dt * (phi * V_k + (1.0 - phi) * V_stream)
        else:
            V_k = state.V.copy()
            R_k = state.R.copy()
        if phi == 0.0:
            return Attempt(dt=dt, R=R_k, V=V_k, V_jump=V_jump, contacts=contacts)
        R_new = np.empty_like(state.R)
        V_new = np.empty_like(state.V)
        if self._mask.size != state.count:
            self._mask = np.ones(state.count)
        mask = self._mask
        self.forces.field_mask(R_k, mask)
        F_k = np.empty_like(F)
        floor = ERROR_FLOOR * float(state.radius.sum())
        k_max = g.k_desired if self.adaptive else g.max_iterations
        err_1 = err = math.nan
        errors = []
        changes = []

        def attempt(K: int, converged: bool) -> Attempt:
            return Attempt(
                dt=dt,
                R=R_k,
                V=V_k,
                V_jump=V_jump,
                contacts=contacts,
                K=K,
                err_1=err_1,
                err=err,
                converged=converged,
            )

        for K in range(1, k_max + 1):
            if g.field_edge == "iterate" and K > 1:
                self.forces.field_mask(R_k, mask)
            self.forces.evaluate(R_k, V_k, mask, F_k)
            change, travel, scale = ki.phi_update(
                state.R, V_stream, W, F, F_k, inv_m, dt, phi, R_k, R_new, V_new
            )
            self.iterations += 1
            err = change / max(travel, floor)
            errors.append(err)
            changes.append(change)
            R_k, R_new = R_new, R_k
            V_k, V_new = V_new, V_k
            if K == 1:
                err_1 = err
            if not math.isfinite(err):
                if not self.adaptive:
                    break
                return attempt(K, False)
            if err <= g.tol or change <= 16.0 * EPS * (scale + travel):
                return attempt(K, True)
            if self.adaptive and K >= 2 and err > 1e3 * max(err_1, 1e-300):
                return attempt(K, False)
            # diverging: the differences between iterates grow three times in a row (err_K
            # itself can oscillate: its denominator |r^K - r^L| turns with a gyrating iterate)
            if not self.adaptive and K >= 4 and changes[-1] > changes[-2] > changes[-3] > changes[-4]:
                break
        if not self.adaptive:
            rate = changes[-1] / changes[-2] if len(changes) > 1 and changes[-2] > 0 else math.nan
            raise SimulationError(
                f"{where}: fixed-step implicit iteration did not converge at dt = {dt:.4g} s after "
                f"{len(errors)} iterations (err = {errors[-1]:.3g} > tol = {g.tol:g}, contraction "
                f"ratio {rate:.3g} of successive iterate differences); the fixed point contracts only when "
                f"(phi dt)^2 |dF/dr|/m < 1 and phi dt |q B|/m < 1: use a smaller dt or 'adaptive-phi'"
            )
        return attempt(k_max, False)
